"""The HDF5 library store: round trip, merge, lazy per-process reads, and damaged files."""

import multiprocessing as mp
import pickle

import h5py
import numpy as np
import pytest

from formats import InputError, MissingFileError
from formats.library import META_FIELDS, Library, LibraryChunk, LibraryError, library_info, merge_libraries, write_library
from scenes.worlds import WORLD_FIELDS, World


def _chunk(n, sites, seed=0, size=8, n_worlds=2):
    rng = np.random.default_rng(seed)
    frames = rng.uniform(-1, 1, (n, 3, size, size)).astype(np.float32)
    meta = {"site_index": rng.integers(0, len(sites), n), "utc_s": 1.7e9 + np.arange(n) * 600.0,
            "lat": np.full(n, 19.6), "lon": np.full(n, -156.0), "sun_elevation_deg": rng.uniform(1, 80, n),
            "sun_azimuth_deg": rng.uniform(0, 360, n), "heading_deg": rng.uniform(0, 360, n),
            "world_id": rng.integers(0, n_worlds, n), "clip_id": np.arange(n) // 3}
    worlds = np.stack([World(visibility_m=1.0 + i + seed).to_vector() for i in range(n_worlds)])
    return LibraryChunk(frames=frames, meta={k: np.asarray(v) for k, v in meta.items()}, sites=list(sites),
                        worlds=worlds, world_fields=list(WORLD_FIELDS))


def test_round_trip_float16_and_metadata(tmp_path):
    c = _chunk(10, ["kona", "champaign"])
    p = write_library(tmp_path / "a.h5", c, attrs={"builder": "test"})
    lib = Library(p)
    assert lib.n_frames == 10 and lib.sites == ["kona", "champaign"] and (lib.height, lib.width) == (8, 8)
    got = lib.read_frames([7, 2, 7])
    # float16 storage: relative error ≤ 2^-11 (half-precision mantissa)
    assert np.allclose(got, c.frames[[7, 2, 7]], atol=1e-3)
    for k in META_FIELDS:
        assert np.allclose(lib.meta[k], c.meta[k], rtol=1e-6), k
    assert lib.world(int(c.meta["world_id"][3]))["visibility_m"] == 1.0 + c.meta["world_id"][3]
    with h5py.File(p) as f:
        assert f["frames"].chunks == (1, 3, 8, 8)       # one chunk per frame: random reads stay cheap
    info = library_info(p)
    assert info["n_frames"] == 10 and sum(info["frames_per_site"].values()) == 10


def test_merge_remaps_sites_and_worlds(tmp_path):
    a = write_library(tmp_path / "a.h5", _chunk(6, ["kona", "champaign"], seed=0))
    b = write_library(tmp_path / "b.h5", _chunk(5, ["lake_ohrid", "kona"], seed=1, n_worlds=3))
    m = Library(merge_libraries([a, b], tmp_path / "m.h5"))
    la, lb = Library(a), Library(b)
    assert m.sites == ["kona", "champaign", "lake_ohrid"] and m.n_frames == 11 and len(m.worlds) == 5
    names = [m.sites[i] for i in m.meta["site_index"]]
    assert names == [la.sites[i] for i in la.meta["site_index"]] + [lb.sites[i] for i in lb.meta["site_index"]]
    # frame 6 + j of the merge is frame j of b, with b's world (offset by a's 2 worlds)
    for j in range(5):
        assert np.array_equal(m.read_frames([6 + j]), lb.read_frames([j]))
        assert m.world(m.meta["world_id"][6 + j]) == lb.world(lb.meta["world_id"][j])


def _read_in_child(lib):
    return lib.read_frames([1, 4]).sum()


def test_lazy_open_is_per_process(tmp_path):
    lib = Library(write_library(tmp_path / "a.h5", _chunk(6, ["kona"])))
    want = lib.read_frames([1, 4]).sum()          # the parent has an open handle now
    assert pickle.loads(pickle.dumps(lib))._file is None
    with mp.get_context("fork").Pool(2) as pool:   # forked workers must reopen, not share, the handle
        got = pool.map(_read_in_child, [lib] * 4)
    assert np.allclose(got, want)


def test_damaged_files_give_one_line_errors(tmp_path):
    p = write_library(tmp_path / "a.h5", _chunk(40, ["kona"], size=16))
    with pytest.raises(MissingFileError):
        Library(tmp_path / "none.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all" * 100)
    with pytest.raises(LibraryError, match="corrupt"):
        Library(junk)
    data = p.read_bytes()
    for cut in (len(data) // 2, len(data) - 5000, 1000):
        t = tmp_path / f"cut{cut}.h5"
        t.write_bytes(data[:cut])
        with pytest.raises(LibraryError) as e:
            Library(t)
        msg = str(e.value)
        assert ("truncated" in msg or "corrupt" in msg) and "\n" not in msg and str(t) in msg
    with h5py.File(p, "r+") as f:
        f.attrs["complete"] = False
    with pytest.raises(LibraryError, match="incomplete"):
        Library(p)
    with h5py.File(p, "r+") as f:
        f.attrs["complete"] = True
        del f["meta/world_id"]
    with pytest.raises(LibraryError, match="world_id"):
        Library(p)
    assert issubclass(LibraryError, InputError)


def test_inconsistent_chunk_is_refused(tmp_path):
    c = _chunk(4, ["kona"])
    with pytest.raises(ValueError, match="site_index"):
        LibraryChunk(frames=c.frames, meta={**c.meta, "site_index": np.array([0, 0, 1, 0])}, sites=["kona"],
                     worlds=c.worlds, world_fields=c.world_fields)
    with pytest.raises(ValueError, match="rows"):
        LibraryChunk(frames=c.frames, meta={**c.meta, "lat": np.zeros(3)}, sites=["kona"], worlds=c.worlds,
                     world_fields=c.world_fields)
