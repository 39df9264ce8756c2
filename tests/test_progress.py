"""The progress bar: drawn only on a terminal, after its delay, outside ``disabled``."""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

from hexaid.progress import Progress, disabled, is_enabled


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_draws_on_a_tty_after_the_delay_and_erases_itself():
    out = _Tty()
    with Progress("reading x.ulg", 200, stream=out, delay_s=0.0, width=10) as bar:
        bar.update(100)
        assert out.getvalue() == "\rreading x.ulg [#####.....]  50 %"
    text = out.getvalue()
    assert text.endswith("\r") and text.count("\r") == 3   # bar, blanks, carriage return
    assert not bar.shown


def test_nothing_before_the_delay_or_off_a_tty():
    quick = _Tty()
    with Progress("a", 10, stream=quick, delay_s=60.0) as bar:
        bar.update(5)
    assert quick.getvalue() == ""
    pipe = io.StringIO()                       # not a terminal
    with Progress("a", 10, stream=pipe, delay_s=0.0) as bar:
        bar.update(5)
    assert pipe.getvalue() == ""


def test_disabled_block_hides_bars():
    out = _Tty()
    assert is_enabled()
    with disabled(True):
        assert not is_enabled()
        with Progress("a", 10, stream=out, delay_s=0.0) as bar:
            bar.update(10)
        with disabled(False):                  # cannot re-enable inside a disabled block
            assert not is_enabled()
    assert is_enabled() and out.getvalue() == ""


def test_cli_json_to_stdout_disables_bars(monkeypatch, tmp_path):
    """``--json -`` runs the command inside ``disabled``."""
    import hexaid.cli.info as info
    from hexaid.cli import main

    seen = []
    monkeypatch.setattr(info, "run", lambda args: seen.append(is_enabled()) or 0)
    log = tmp_path / "x.ulg"
    log.write_bytes(b"")
    main(["info", str(log), "--json", "-"])
    main(["info", str(log)])
    assert seen == [False, True]


def test_counter_shows_k_of_n_and_eta():
    from hexaid.progress import Progress, eta_text

    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = Tty()
    bar = Progress("hexaid batch: flights", total=4, stream=s, delay_s=0.0, counter=True)
    bar.update(0)
    bar.update(1)
    bar.update(1)                     # the same count: not drawn again
    text = s.getvalue()
    assert text.count("\r") == 2 and "0/4, ETA unknown" in text and "1/4, ETA " in text
    assert eta_text(90.0, 3, 5) == "ETA 1m00s" and eta_text(1.0, 4, 4) == "ETA 0s"
    bar.close()
    assert s.getvalue().endswith("\r")


def test_working_indicator_on_a_terminal_only():
    import time

    from hexaid.progress import disabled, working

    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = Tty()
    with working("hexaid report", stream=s, delay_s=0.0) as w:
        w.set_stage("aligning the clocks")
        time.sleep(0.3)
    text = s.getvalue()
    assert "hexaid report: aligning the clocks … " in text and text.endswith("\r")
    plain = io.StringIO()
    with working("x", stream=plain, delay_s=0.0) as w:
        w.set_stage("y")
    assert plain.getvalue() == ""
    s2 = Tty()
    with disabled(), working("x", stream=s2, delay_s=0.0) as w:
        w.set_stage("y")
    assert s2.getvalue() == ""


# --------------------------------------------------------------------------- the commands
SAMPLES = Path(__file__).resolve().parents[1] / "data" / "samples"


def _run_on(stream, monkeypatch, argv) -> int:
    """``hexaid ARGV`` with stderr replaced by ``stream``, every indicator due at once."""
    import hexaid.progress as progress
    from hexaid.cli import main

    monkeypatch.setattr(progress, "DELAY_S", 0.0)
    monkeypatch.setattr(sys, "stderr", stream)
    return main(argv)


def test_ident_and_replay_show_their_stages_on_a_terminal(monkeypatch, capsys, tmp_path):
    tty = _Tty()
    assert _run_on(tty, monkeypatch, ["ident", str(SAMPLES / "ident"), "--interval", "1", "12",
                                      "--plot", str(tmp_path / "p")]) == 0
    text = tty.getvalue()
    assert "\rhexaid ident: identifying the thrust model and the delays … " in text
    assert f"\rhexaid ident: drawing the fit plots into {tmp_path / 'p'} … " in text
    assert text.endswith("\r") and text.rstrip("\r").endswith(" ")      # erased at the end
    tty = _Tty()
    out = tmp_path / "d.csv"
    assert _run_on(tty, monkeypatch, ["replay", str(SAMPLES / "circle"), "--out", str(out)]) == 0
    text = tty.getvalue()
    assert "\rhexaid replay: replaying the DOB … " in text
    assert f"\rhexaid replay: writing {out} … " in text and text.endswith("\r")
    assert "identifying" not in text          # the circle's vehicle file lacks nothing
    assert "hexaid replay" not in capsys.readouterr().out     # never on stdout
    tty = _Tty()                                    # tau LOG identifies when it has no delays
    assert _run_on(tty, monkeypatch, ["tau", str(SAMPLES / "ident")]) == 0
    assert "\rhexaid tau: identifying the delays of flight.ulg … " in tty.getvalue()


def test_commands_are_quiet_with_json_to_stdout_or_off_a_terminal(monkeypatch, capsys):
    tty = _Tty()
    assert _run_on(tty, monkeypatch, ["replay", str(SAMPLES / "circle"), "--json", "-"]) == 0
    assert "hexaid replay" not in tty.getvalue()
    assert json.loads(capsys.readouterr().out)["samples"] > 0    # stdout is the JSON only
    pipe = io.StringIO()                                           # stderr not a terminal
    assert _run_on(pipe, monkeypatch, ["ident", str(SAMPLES / "ident"), "--interval",
                                       "1", "12"]) == 0
    assert "hexaid ident" not in pipe.getvalue() and "\r" not in pipe.getvalue()


def test_bin_and_mcap_imports_show_an_indicator(monkeypatch, tmp_path):
    """The formats without a byte counter (DataFlash, MCAP) get an elapsed-time line."""
    import time

    import hexaid.io.mavlink as mavlink
    import hexaid.io.mcap_log as mcap_log
    import hexaid.progress as progress
    from hexaid.io.read import _read

    def slow(path, **_options):
        time.sleep(0.05)
        return path.name

    monkeypatch.setattr(mavlink, "read_mavlink", slow)
    monkeypatch.setattr(mcap_log, "read_mcap", slow)
    monkeypatch.setattr(progress, "DELAY_S", 0.0)
    for fmt in ("bin", "mcap"):
        s = _Tty()
        monkeypatch.setattr(sys, "stderr", s)
        assert _read(tmp_path / f"x.{fmt}", fmt, {}) == f"x.{fmt}"
        assert f"\rhexaid: reading x.{fmt} … " in s.getvalue() and s.getvalue().endswith("\r")
    s = _Tty()
    monkeypatch.setattr(sys, "stderr", s)
    with disabled():
        _read(tmp_path / "x.bin", "bin", {})
    assert s.getvalue() == ""
