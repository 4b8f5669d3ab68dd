import io
import json
import os
import signal
import zipfile

import numpy as np
import pytest
from helpers import MARKER, planted_files, signed

from evolve.core import store
from evolve.errors import UsageError


def test_record_round_trip(tmp_path):
    arrays = {"a": np.arange(5, dtype=np.float32), "b": np.eye(3)}
    store.save(tmp_path / "r.evolve", "thing", arrays, {"n": 3, "big": 2**100, "none": None})
    loaded, meta = store.load(tmp_path / "r.evolve", "thing")
    assert all(
        np.array_equal(loaded[k], v) and loaded[k].dtype == v.dtype for k, v in arrays.items()
    )
    assert meta["n"] == 3 and meta["big"] == 2**100 and meta["none"] is None
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_champion_round_trip(tmp_path):
    params = np.random.default_rng(0).normal(size=17).astype(np.float32)
    store.save_champion(tmp_path, {"params": params}, {"generation": 3, "fitness": 12.5})
    loaded, meta = store.load_champion(tmp_path)
    assert np.array_equal(loaded["params"], params) and loaded["params"].dtype == np.float32
    assert meta["generation"] == 3 and meta["format_version"] == store.FORMAT_VERSION
    with pytest.raises(UsageError, match="has no champion yet"):
        store.load_champion(tmp_path / "elsewhere")


def flip_byte(data: bytes, index: int) -> bytes:
    changed = bytearray(data)
    changed[index] ^= 0x01
    return bytes(changed)


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda d: d[: len(d) // 2], "checksum mismatch"),
        (lambda d: d[:20], "not an evolve file"),
        (lambda d: b"", "not an evolve file"),
        (lambda d: flip_byte(d, len(d) - 30), "checksum mismatch"),
        (lambda d: d.replace(b'"generation":3', b'"generation":4'), "checksum mismatch"),
        (lambda d: d.replace(b'"kind":"champion"', b'"kind":"checkpoint"'), "expected a champion"),
    ],
)
def test_damaged_files_are_named(tmp_path, damage, message):
    store.save_champion(tmp_path, {"params": np.zeros(4, dtype=np.float32)}, {"generation": 3})
    path = tmp_path / store.CHAMPION_FILE
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(store.CorruptFile, match=message) as info:
        store.load_champion(tmp_path)
    assert str(path) in str(info.value)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(store.CorruptFile, match="x.evolve: missing"):
        store.load(tmp_path / "x.evolve", "checkpoint")


@pytest.mark.parametrize("name", sorted(planted_files()))
def test_a_planted_pickle_is_never_executed(tmp_path, name):
    if os.path.exists(MARKER):
        os.unlink(MARKER)
    (tmp_path / store.CHAMPION_FILE).write_bytes(planted_files()[name])
    with pytest.raises(store.CorruptFile):
        store.load_champion(tmp_path)
    assert not os.path.exists(MARKER)


def champion_header():
    honest = store.encode("champion", {"params": np.zeros(1, dtype=np.float32)}, {})
    header = json.loads(honest.split(b"\n", 1)[0])
    header.pop("sha256")
    return header


def npy_member(header: str, data: bytes) -> bytes:
    """A `.npy` file with a version 1.0 header `header` (a dict literal) and raw `data`."""
    text = header.encode() + b" " * (-(len(header) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text + data


def zipped(members: dict[str, bytes], compression=zipfile.ZIP_STORED) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def bomb():
    """A small npz whose one member inflates to 128 MiB of zeros."""
    zeros = io.BytesIO()
    np.save(zeros, np.zeros(16 << 20))
    return zipped({"params.npy": zeros.getvalue()}, zipfile.ZIP_DEFLATED)


@pytest.mark.parametrize(
    "payload, message",
    [
        (lambda: bomb(), "array 'params': compressed"),
        (
            lambda: zipped(
                {
                    "params.npy": npy_member(
                        "{'descr': '<f8', 'fortran_order': False, 'shape': (10000000000000,), }",
                        b"\0" * 8,
                    )
                }
            ),
            r"array 'params': declares shape \(10000000000000,\) of float64 \(8\d{13} bytes\), holds 8",
        ),
        (
            lambda: zipped(
                {
                    "params.npy": npy_member(
                        "{'descr': [('a', '<f8')], 'fortran_order': False, 'shape': (1,), }",
                        b"\0" * 8,
                    )
                }
            ),
            r"array 'params': dtype \[\('a', '<f8'\)\]",
        ),
    ],
    ids=["zip bomb", "huge declared shape", "structured dtype"],
)
def test_arrays_are_checked_before_they_are_built(tmp_path, payload, message):
    path = tmp_path / store.CHAMPION_FILE
    data = payload()
    assert len(data) < 1 << 20
    path.write_bytes(signed(champion_header(), data))
    with pytest.raises(store.CorruptFile, match=message) as info:
        store.load_champion(tmp_path)
    assert str(info.value).startswith(str(path))


def test_overlapping_members_cannot_multiply_the_memory(tmp_path):
    member = npy_member("{'descr': '<f8', 'fortran_order': False, 'shape': (4,), }", b"\0" * 32)
    payload = bytearray(zipped({"a.npy": member}))
    entry = payload.rindex(b"PK\x01\x02")  # the central directory entry, repeated: same data
    directory = bytes(payload[entry : payload.rindex(b"PK\x05\x06")])
    end = bytearray(payload[payload.rindex(b"PK\x05\x06") :])
    copies = 50
    renamed = [directory.replace(b"a.npy", f"{i:05d}".encode()[:5]) for i in range(copies)]
    end[8:10] = end[10:12] = copies.to_bytes(2, "little")
    end[12:16] = (len(directory) * copies).to_bytes(4, "little")
    crafted = bytes(payload[:entry]) + b"".join(renamed) + bytes(end)
    (tmp_path / store.CHAMPION_FILE).write_bytes(signed(champion_header(), crafted))
    with pytest.raises(store.CorruptFile, match="declare more bytes than the file holds"):
        store.load_champion(tmp_path)


@pytest.mark.parametrize(
    "line",
    [b"[" * 100_000, b'{"format": "evolve", "n": 1' + b"0" * 5000 + b"}", b"\xff\xfe"],
    ids=["deeply nested", "a 5000-digit number", "not UTF-8"],
)
def test_a_header_that_cannot_be_parsed_is_not_an_evolve_file(tmp_path, line):
    path = tmp_path / "gen-000001.evolve"
    path.write_bytes(line + b"\n" + zipped({}))
    with pytest.raises(store.CorruptFile, match="not an evolve file"):
        store.load(path, "checkpoint")


@pytest.fixture
def alarm():
    """Fail (rather than hang) a test that blocks for more than 5 s."""

    def hung(signum, frame):
        raise AssertionError("blocked")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(5)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize(
    "plant, message",
    [
        (lambda p: os.symlink("/dev/zero", p), "is a symbolic link"),
        (os.mkfifo, "is not a regular file"),
        (os.mkdir, "is a directory"),
    ],
    ids=["symlink to /dev/zero", "FIFO", "directory"],
)
def test_a_record_that_is_not_a_regular_file_is_refused_at_once(tmp_path, alarm, plant, message):
    plant(tmp_path / store.CHAMPION_FILE)
    with pytest.raises(store.CorruptFile, match=message):
        store.load_champion(tmp_path)


def test_a_record_bigger_than_the_cap_is_refused_before_it_is_read(tmp_path, monkeypatch):
    store.save_champion(tmp_path, {"params": np.zeros(1000, dtype=np.float32)}, {})
    monkeypatch.setattr(store, "MAX_BYTES", 1000)
    with pytest.raises(store.CorruptFile, match="more than the 1000 such a file may hold"):
        store.load_champion(tmp_path)
