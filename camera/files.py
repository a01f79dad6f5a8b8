"""Finding raw frames in a folder and reading their images and EXIF times.

Three layouts: one mosaic per file, one 4-channel image (I0, I45, I90,
I135) per file, or four files per frame (``<stem>_0``, ``_45``, ``_90``,
``_135``). PNG and TIFF are read with Pillow, 16-bit data kept as is.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import numpy as np


IMAGE_SUFFIXES = (".png", ".tif", ".tiff")
INPUT_KINDS = ("auto", "mosaic", "stack")
ANGLES = (0, 45, 90, 135)
_STACK_FILE = re.compile(r"^(?P<key>.+?)[_-](?:i|I)?(?P<angle>0|45|90|135)$")


@dataclasses.dataclass(frozen=True)
class RawFrame:
    """One frame's raw file(s).

    Attributes
    ----------
    key : str
        The frame's name: its file name, or for four-file stacks the common
        stem (``scene_0.png`` … ``scene_135.png`` → ``scene``).
    paths : tuple of Path
        One file (a mosaic or a 4-channel image) or four (0°, 45°, 90°, 135°).
    """

    key: str
    paths: tuple[Path, ...]

    @property
    def name(self) -> str:
        """What error messages call it (the file, or the first of four)."""
        return str(self.paths[0])


def find_raw_frames(raw_dir: str | os.PathLike, kind: str = "auto") -> list[RawFrame]:
    """List the raw frames in ``raw_dir`` (PNG/TIFF, not recursive).

    Parameters
    ----------
    raw_dir : path-like
        Folder of raw images.
    kind : {"auto", "mosaic", "stack"}
        ``"stack"`` groups files named ``<stem>_0/_45/_90/_135`` into one
        frame (a lone 4-channel image is a stack as well); ``"mosaic"`` takes
        every file as its own frame; ``"auto"`` groups when every file fits
        the four-file naming, else takes files one by one.

    Raises
    ------
    OSError
        Missing folder. ValueError: no images, or incomplete four-file groups.
    """
    if kind not in INPUT_KINDS:
        raise ValueError(f"input kind must be one of {INPUT_KINDS} (got {kind!r})")
    root = Path(raw_dir)
    if not root.is_dir():
        raise OSError(f"{root}: raw frame folder not found")
    files = sorted(p for p in root.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES
                   and not p.name.startswith("."))
    if not files:
        raise ValueError(f"{root}: no PNG or TIFF images here")
    matches = {p: _STACK_FILE.match(p.stem) for p in files}
    group = kind == "stack" and any(matches.values()) or (kind == "auto" and all(matches.values()))
    if not group:
        return [RawFrame(key=p.name, paths=(p,)) for p in files]
    groups: dict[str, dict[int, Path]] = {}
    singles = []
    for p, m in matches.items():
        if m is None:
            singles.append(RawFrame(key=p.name, paths=(p,)))
            continue
        g = groups.setdefault(m["key"], {})
        a = int(m["angle"])
        if a in g:
            raise ValueError(f"{p}: two files for the {a}° analyzer of frame {m['key']!r} ({g[a].name}, {p.name})")
        g[a] = p
    frames = list(singles)
    for key, g in sorted(groups.items()):
        missing = [a for a in ANGLES if a not in g]
        if missing:
            first = next(iter(g.values()))
            raise ValueError(f"{first}: frame {key!r} lacks the file(s) for {', '.join(f'{a}°' for a in missing)}; "
                             f"a four-file frame needs {key}_0, {key}_45, {key}_90 and {key}_135")
        frames.append(RawFrame(key=key, paths=tuple(g[a] for a in ANGLES)))
    return frames


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG or TIFF into a NumPy array [H, W] or [H, W, C] of its stored integer type.

    TIFF goes through tifffile (any sample layout); PNG through Pillow.
    Errors name the file.
    """
    path = Path(path)
    try:
        if path.suffix.lower() in (".tif", ".tiff"):
            import tifffile

            a = tifffile.imread(path)
            if a.ndim == 3 and a.shape[0] in (3, 4) and a.shape[-1] not in (3, 4):
                a = np.moveaxis(a, 0, -1)  # planar (C, H, W) → (H, W, C)
        else:
            from PIL import Image

            with Image.open(path) as im:
                if im.mode in ("I;16", "I;16B", "I;16L"):
                    a = np.asarray(im, dtype=np.uint16)
                else:
                    a = np.asarray(im)
    except FileNotFoundError:
        raise OSError(f"{path}: file not found") from None
    except Exception as exc:  # decoders raise many types on corrupt files
        raise ValueError(f"{path}: not a readable PNG/TIFF image ({type(exc).__name__}: {exc})") from None
    if a.dtype.byteorder == ">":
        a = a.astype(a.dtype.newbyteorder("="))
    return a


def read_image_datetime(path: str | os.PathLike) -> str | None:
    """The camera's local date-time of a PNG/TIFF: EXIF DateTimeOriginal, else TIFF DateTime.

    Returns the raw ``"YYYY:MM:DD HH:MM:SS[.fff]"`` text (with EXIF
    sub-seconds appended when present), or None when there is none.
    """
    path = Path(path)
    original = subsec = plain = None
    try:
        if path.suffix.lower() in (".tif", ".tiff"):
            import tifffile

            with tifffile.TiffFile(path) as tf:
                tags = tf.pages[0].tags
                plain = tags["DateTime"].value if "DateTime" in tags else None
                exif = tags["ExifTag"].value if "ExifTag" in tags else {}
                original = exif.get("DateTimeOriginal")
                subsec = exif.get("SubsecTimeOriginal") or exif.get("SubSecTimeOriginal")
        else:
            from PIL import Image

            with Image.open(path) as im:
                ex = im.getexif()
                plain = ex.get(306)
                sub = ex.get_ifd(0x8769)
                original, subsec = sub.get(36867), sub.get(37521)
    except FileNotFoundError:
        raise OSError(f"{path}: file not found") from None
    except Exception as exc:
        raise ValueError(f"{path}: cannot read its metadata ({type(exc).__name__}: {exc})") from None
    text = original or plain
    if not text:
        return None
    text = str(text).strip().rstrip("\x00")
    if subsec and "." not in text:
        text = f"{text}.{str(subsec).strip()}"
    return text
