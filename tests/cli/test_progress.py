"""Progress lines on stderr: shown on a terminal or when forced, never with quiet; the cold-cache notice."""
import io
import os

import pytest

from ase_msm.cli import progress as progress_module
from ase_msm.cli.progress import Progress, cold_cache, compile_notice


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_hidden_on_a_pipe_unless_forced():
    pipe = io.StringIO()
    with Progress(3, "job", stream=pipe) as p:
        p.advance()
    assert pipe.getvalue() == "" and p.lines == 0


def test_quiet_wins_over_force():
    out = io.StringIO()
    with Progress(2, "job", stream=out, force=True, quiet=True) as p:
        p.advance(2)
    assert out.getvalue() == ""


def test_forced_lines_count_done_total_eta_and_note():
    out = io.StringIO()
    with Progress(3, "young --sweep", stream=out, force=True) as p:
        p.advance(note="cutoff 0.8")
        p.advance()
        p.advance()
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 == p.lines
    assert lines[0].startswith("young --sweep: 1/3, ") and "ETA" in lines[0] and lines[0].endswith("cutoff 0.8")
    assert lines[2].startswith("young --sweep: 3/3, ") and "ETA" not in lines[2] and "done" in lines[2]


def test_terminal_redraws_in_place_and_close_ends_the_line():
    tty = Terminal()
    with Progress(2, "run", stream=tty) as p:
        p.advance(note="a much longer note than the next")
        p.clear()
        p.advance()
    text = tty.getvalue()
    assert text.count("\r") >= 3 and "\n" not in text[:-1] and text.endswith("\n")
    assert "run: 2/2" in text


def test_log_lines_clear_the_progress_line_first():
    tty, log = Terminal(), io.StringIO()
    with Progress(2, "run", stream=tty) as p:
        p.advance()
        above = p.above(log)
        above.write("effect 0.1 s\n")
        above.flush()
    assert log.getvalue() == "effect 0.1 s\n" and tty.getvalue().count("\r") >= 3
    assert p.above(None) is None


def test_bad_total_is_a_value_error():
    with pytest.raises(ValueError, match="total=-1"):
        Progress(-1, "x")


def test_cold_cache_follows_the_index_files(tmp_path, monkeypatch):
    (tmp_path / "fake_kernels.py").write_text("x = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(progress_module, "KERNEL_MODULE", "fake_kernels")
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert cold_cache()
    notice = io.StringIO()
    assert compile_notice(stream=notice) and "compiling the numba kernels" in notice.getvalue()
    assert not compile_notice(quiet=True, stream=notice)
    os.mkdir(tmp_path / "__pycache__")
    (tmp_path / "__pycache__" / "fake_kernels.two_pass-1.py311.nbi").write_bytes(b"")
    assert not cold_cache()
    assert not compile_notice(stream=io.StringIO())
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))  # numba caches only there then
    assert cold_cache()


def test_table_rows_print_as_their_points_arrive(capsys, tmp_path, monkeypatch):
    """``cube --seeds`` and ``run`` on a sweep: each point's row (a report for ``run``) is on
    standard output before the next point starts, and every row once (none again at the end).
    (``--quiet`` would print none: it keeps standard output for errors.)"""
    import sys

    import ase_msm.scenes.executor as executor
    from ase_msm.cli import main
    from ase_msm.cli import paper_commands as paper
    from ase_msm.scenes import scene_from_dict

    monkeypatch.chdir(tmp_path)
    original, run_group = paper.cube, executor.run_group

    def cube(*args, **kwargs):  # the paper cube on a 5^3 box: the same code path, faster
        scene = original(*args, **kwargs)
        scene.network.box = [5.0] * 3
        return scene

    def rows_so_far(scenes, *args, **kwargs):
        printed = sys.stdout.getvalue().splitlines()
        seen.append((sum(line.startswith(("   k ", "  kL ")) for line in printed),
                     sum(line.startswith("== ") for line in printed)))
        return run_group(scenes, *args, **kwargs)

    monkeypatch.setattr(paper, "cube", cube)
    monkeypatch.setattr(executor, "run_group", rows_so_far)
    seen = []
    assert main(["cube", "--rules", "k", "kL", "--seeds", "1", "2"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert [rows for rows, _ in seen] == [0, 1, 2, 3]
    assert sum(line.startswith(("   k ", "  kL ")) for line in table) == 8  # 4 rows, then mean and std per rule
    seen = []
    scene = scene_from_dict(dict(name="small", outputs=["bulk_stress"], network=dict(box=[4.0] * 3, seed=5),
                                 sweep={"network.seed": [5, 6, 7]}))
    (tmp_path / "s.toml").write_text(scene.to_toml())
    assert main(["run", "s.toml"]) == 0
    assert [reports for _, reports in seen] == [0, 1, 2]
    assert sum(line.startswith("== ") for line in capsys.readouterr().out.splitlines()) == 3
