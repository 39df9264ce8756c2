"""Bad input through the CLI: one line on stderr, exit 2, nothing else on either stream."""

from __future__ import annotations

import numpy as np
import pytest

from hexaid.cli import main


@pytest.mark.parametrize("suffix", [".bin", ".tlog", ".ulg", ".mcap"])
def test_random_bytes_give_one_line(tmp_path, capfd, suffix):
    path = tmp_path / f"noise{suffix}"
    path.write_bytes(np.random.default_rng(3).integers(0, 256, 20_000, dtype=np.uint8).tobytes())
    rc = main(["info", str(path), "--json", "-"])
    out, err = capfd.readouterr()
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0], err[:300]
    assert "Traceback" not in err
