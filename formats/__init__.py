"""polargeo's interchange formats: frames, sequences, atomic writes, typed input errors.

Depends on NumPy, OpenEXR (imported when a frame is read or written) and
:mod:`physics` (UTC parsing, the fisheye camera); never on Mitsuba, JAX
solvers or torch, so reading a sequence stays cheap. The formats are
described in docs/design.md.
"""

from formats.atomic import (atomic_path, check_output_file, check_output_folder, pid_alive, write_bytes, write_json,
                            write_text)
from formats.errors import InputError, MissingFileError, read_input, read_json, read_toml
from formats.frame import ANALYZER_CHANNELS, STOKES_CHANNELS, TRUTH_ATTRIBUTES, Frame, read_frame, write_frame
from formats.usable import MIN_FRAME_PX, check_frame_path, check_usable_frame, max_polarized_fraction
from formats.sequence import (SEQUENCE_FILE, Sequence, frame_filename, read_sequence, write_sequence,
                              write_sequence_json)
from formats.library import (FORMAT, META_FIELDS, VERSION, Library, LibraryChunk, LibraryError, library_info,
                             merge_libraries, write_library)

__all__ = ["pid_alive", "check_output_file", "check_output_folder", "MIN_FRAME_PX", "check_frame_path",
           "check_usable_frame", "max_polarized_fraction", "atomic_path", "write_bytes", "write_json", "write_text",
           "InputError", "MissingFileError", "read_input", "read_json", "read_toml",
           "ANALYZER_CHANNELS", "STOKES_CHANNELS", "TRUTH_ATTRIBUTES", "Frame", "read_frame", "write_frame",
           "SEQUENCE_FILE", "Sequence", "frame_filename", "read_sequence", "write_sequence",
           "write_sequence_json",
           "FORMAT", "META_FIELDS", "VERSION", "Library", "LibraryChunk", "LibraryError", "library_info",
           "merge_libraries", "write_library"]
