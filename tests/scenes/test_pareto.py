"""The Pareto view: fronts, the row contract, CSV and plot."""
import csv
import io

import pytest

from ase_msm.cli import main
from ase_msm.cli.plots import plot_pareto
from ase_msm.cli.tables import format_table
from ase_msm.scenes.pareto import MEASURES, cheapest, mark_fronts, pareto_rows, rows_from_samples, write_csv


def _rows(points):
    rows = []
    for t, value in points:
        row = {name: value for name, *_ in MEASURES}
        row.update(t_cube=t, t_block=t, E_ratio=1 + value, bulk_ratio=1 - value)
        rows.append(row)
    return rows


def test_front_keeps_exactly_the_undominated_rows():
    rows = _rows([(1.0, 0.5), (2.0, 0.1), (3.0, 0.2), (0.5, 0.9), (2.0, 0.1), (4.0, 0.05)])
    mark_fronts(rows)
    on = [bool(r["front"]) for r in rows]
    assert on == [True, True, False, True, True, True]  # (3, 0.2) is beaten by (2, 0.1); ties both stay
    assert all(set(r["front"]) == {n for n, *_ in MEASURES} for r in rows if r["front"])
    assert cheapest(rows, "Dt_s22", 0.15)["t_cube"] == 2.0
    assert cheapest(rows, "Dt_s22", 0.01) is None


@pytest.fixture(scope="module")
def tiny_rows():
    grid = dict(seeds=(1, 2), variants=("k const", "kL-tune"), cutoffs=(0.885,), radii=(1.0, 1.5),
                solvers=(("newton", 1e-8),), nus=(0.25,), cube_box=[6.0, 6.0, 6.0], block_box=[10.0, 4.0, 4.0])
    samples = io.StringIO()
    rows = pareto_rows(grid=grid, samples_file=samples)
    lines = samples.getvalue().splitlines()
    assert len(lines) == 2 * 2 * 2 + 2 * 2  # seeds x variants x (2 radii on the cube + 1 block)
    assert rows_from_samples(lines) == rows
    partial = rows_from_samples(lines[:-1])  # the last block sample missing: its two radii have one seed
    assert len(partial) == 4 and sum(r["seeds"] == 1 for r in partial) == 2
    return rows


def test_rows_hold_means_spreads_and_stage_times(tiny_rows, tmp_path):
    assert len(tiny_rows) == 4 and all(r["seeds"] == 2 for r in tiny_rows)
    k, tuned = (next(r for r in tiny_rows if r["variant"] == v and r["radius"] == 1.5) for v in ("k const", "kL-tune"))
    assert tuned["Dr_s22"] < 0.2 * k["Dr_s22"]  # kL-tune removes the relaxation (Figure 12)
    assert tuned["t_cube_tuning"] > k["t_cube_tuning"]
    for row in tiny_rows:
        assert row["Dt_s22_sd"] > 0  # two seeds differ
        assert row["t_total"] == pytest.approx(row["t_cube"] + row["t_block"])
        assert row["t_cube"] == pytest.approx(sum(row.get(f"t_cube_{s}", 0) for s in
                                                  ("network", "tuning", "relax", "hardy", "measure")))
    assert any(r["front"] for r in tiny_rows)
    assert "front" in format_table(tiny_rows, markdown=True).splitlines()[0]
    write_csv(tiny_rows, tmp_path / "p.csv")
    with open(tmp_path / "p.csv") as handle:
        assert len(list(csv.DictReader(handle))) == 4
    plot_pareto(tiny_rows, tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 10_000
    for suffix, magic in ((".svg", b"<?xml"), (".pdf", b"%PDF")):  # the format follows the suffix (not PNG bytes)
        plot_pareto(tiny_rows, tmp_path / f"p{suffix}")
        assert (tmp_path / f"p{suffix}").read_bytes().startswith(magic)
    assert (tmp_path / "p.png").read_bytes().startswith(b"\x89PNG")
    with pytest.raises(FileExistsError):
        write_csv(tiny_rows, tmp_path / "p.csv")


def test_pareto_cli_refuses_existing_files(tmp_path, capsys):
    (tmp_path / "p.csv").write_text("keep")
    with pytest.raises(SystemExit) as exit_:
        main(["pareto", "--quick", "--csv", str(tmp_path / "p.csv")])
    assert exit_.value.code == 2 and "exists" in capsys.readouterr().err
    assert (tmp_path / "p.csv").read_text() == "keep"


def test_pareto_resume_rebuilds_the_table_from_the_database(tmp_path, monkeypatch, capsys):
    """Each scene run is a row with its sample; after losing three rows (an interrupted run),
    --resume runs just those three and prints the same table of measures."""
    from ase.db import connect

    import ase_msm.scenes.pareto as pareto
    from ase_msm.base.counters import COUNTS

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(pareto, "QUICK", dict(seeds=(1,), variants=("k const", "kL const"), cutoffs=(0.885,),
                                              radii=(1.0, 1.5), solvers=(("newton", 1e-8),), nus=(0.25,)))
    monkeypatch.setattr(pareto, "BOXES", dict(cube_box=[5.0, 5.0, 5.0], block_box=[10.0, 4.0, 4.0]))
    assert main(["pareto", "--quick", "--db", "r.db", "--csv", "all.csv"]) == 0
    db = connect("r.db")
    assert len(db) == 6  # 2 variants x (2 radii on the cube + 1 block)
    db.delete([row.id for row in db.select()][-3:])
    relaxations = COUNTS["relaxation"]
    assert main(["pareto", "--quick", "--db", "r.db", "--resume", "--csv", "resumed.csv"]) == 0
    assert "3 point(s) already in r.db, not run" in capsys.readouterr().err
    assert COUNTS["relaxation"] - relaxations <= 3 and len(connect("r.db")) == 6
    tables = []
    for name in ("all.csv", "resumed.csv"):
        with open(name) as handle:
            tables.append([{k: v for k, v in row.items() if not k.startswith("t_") and k != "front"}
                           for row in csv.DictReader(handle)])
    assert sorted(tables[0], key=str) == sorted(tables[1], key=str) and len(tables[0]) == 4
