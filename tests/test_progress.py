"""The progress bar: drawn only on a terminal, after its delay, outside ``disabled``."""

from __future__ import annotations

import io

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
