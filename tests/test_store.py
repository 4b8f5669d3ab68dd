import io
import json
import os

import numpy as np
import pytest

from evolve import store
from evolve.errors import UsageError


def test_champion_round_trip(tmp_path):
    params = np.random.default_rng(0).normal(size=17).astype(np.float32)
    store.save_champion(tmp_path, params, {"generation": 3, "fitness": 12.5})
    loaded, meta = store.load_champion(tmp_path, 17)
    assert np.array_equal(loaded, params) and loaded.dtype == np.float32
    assert meta["generation"] == 3 and meta["format_version"] == store.FORMAT_VERSION
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


@pytest.mark.parametrize(
    "damage, message",
    [
        (
            lambda d: (d / "champion.npz").write_bytes((d / "champion.npz").read_bytes()[:40]),
            "checksum",
        ),
        (lambda d: (d / "champion.npz").write_bytes(b""), "checksum"),
        (lambda d: (d / "champion.npz").unlink(), "missing"),
        (lambda d: (d / "champion.json").write_text("{not json"), "unreadable"),
        (lambda d: (d / "champion.json").write_text('{"format_version": 99}'), "format version"),
    ],
)
def test_damaged_files_are_named(tmp_path, damage, message):
    store.save_champion(tmp_path, np.zeros(4, dtype=np.float32), {})
    damage(tmp_path)
    with pytest.raises(UsageError, match=message) as info:
        store.load_champion(tmp_path, 4)
    assert "champion" in str(info.value)


def test_altered_bytes_fail_the_checksum(tmp_path):
    store.save_champion(tmp_path, np.zeros(4, dtype=np.float32), {})
    data = bytearray((tmp_path / "champion.npz").read_bytes())
    data[-30] ^= 0xFF
    (tmp_path / "champion.npz").write_bytes(bytes(data))
    with pytest.raises(UsageError, match="champion.npz: checksum mismatch"):
        store.load_champion(tmp_path, 4)


def test_wrong_size_champion_is_refused(tmp_path):
    store.save_champion(tmp_path, np.zeros(4, dtype=np.float32), {})
    with pytest.raises(UsageError, match="not a champion of 5 parameters"):
        store.load_champion(tmp_path, 5)


class Marker:
    def __reduce__(self):
        return (os.system, (f"touch {MARKER}",))


MARKER = "/tmp/evolve-pickle-marker"


def test_a_planted_pickle_is_never_executed(tmp_path):
    if os.path.exists(MARKER):
        os.unlink(MARKER)
    buffer = io.BytesIO()
    np.savez(buffer, params=np.array([Marker()], dtype=object))
    data = buffer.getvalue()
    (tmp_path / "champion.npz").write_bytes(data)
    import hashlib

    meta = {"format_version": store.FORMAT_VERSION, "sha256": hashlib.sha256(data).hexdigest()}
    (tmp_path / "champion.json").write_text(json.dumps(meta))
    with pytest.raises(UsageError, match="unreadable"):
        store.load_champion(tmp_path, 1)
    assert not os.path.exists(MARKER)
