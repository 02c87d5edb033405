"""The Section 4 cube scene: contracts of the report and of the files it writes."""
import numpy as np
import pytest
from ase.io import read

from ase_msm import Material, random_network
from ase_msm.cli import main
from ase_msm.scenes import cube_scene, deviation, line_points


@pytest.fixture(scope="module")
def cube6():
    return random_network(box=(6.0, 6.0, 6.0), seed=5)


def test_deviations():
    values = np.array([1.0, 2.0, 3.0])
    assert deviation(values) == pytest.approx(np.sqrt(2 / 3))          # Eq. 17
    assert deviation(values, 0.0) == pytest.approx(np.sqrt(14 / 3))    # Eq. 18


def test_line_stays_clear_of_the_border(cube6):
    points = line_points(cube6, radius=1.0, count=11)
    assert np.allclose(points[:, 1:], 3.0)
    assert points[0, 0] == pytest.approx(cube6.cutoff + 1.0)
    assert points[-1, 0] == pytest.approx(6.0 - cube6.cutoff - 1.0)


def test_cube_scene_report_and_files(cube6, tmp_path):
    material = Material(K=100.0, nu=0.3)
    traj, xyz = tmp_path / "c.traj", tmp_path / "c.xyz"
    report = cube_scene(cube6, material, rule="kL", trajectory=traj, extxyz=xyz)
    assert report["converged"]
    # the scaled state is affine: the strain fit returns the imposed strain exactly
    assert np.abs(report["eps_scaled"] - 0.01).max() < 1e-12
    assert report["Delta_t_eps_scaled"] < 1e-12
    # relaxation moves the random network: a measurable, bounded change
    assert 1e-5 < report["Delta_r_eps"] < 5e-3
    assert report["Delta_r_sigma"] == pytest.approx(deviation(report["sigma_relaxed"] - report["sigma_scaled"], 0))
    assert abs(report["mean_sigma_scaled"] / report["theory_sigma"] - 1) < 0.1
    frames = read(traj, index=":")
    assert len(frames) == 2
    assert np.allclose(frames[0].positions, cube6.positions * 1.01)
    relaxed = read(xyz)
    assert np.allclose(relaxed.positions, frames[1].positions)
    for name in ("hardy_sigma_22", "von_mises", "displacement"):
        assert name in relaxed.arrays
    assert np.allclose(relaxed.arrays["displacement"], frames[1].positions - frames[0].positions)
    fixed = ~cube6.inner
    assert np.all(relaxed.arrays["displacement"][fixed] == 0.0)
    with pytest.raises(FileExistsError, match="exists"):
        cube_scene(cube6, material, rule="kL", trajectory=traj)


def test_demo_refuses_to_overwrite(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cube.traj").write_bytes(b"keep me")
    with pytest.raises(SystemExit) as stop:
        main(["demo"])
    assert stop.value.code == 2 and "cube.traj exists" in capsys.readouterr().err
    assert (tmp_path / "cube.traj").read_bytes() == b"keep me"


def test_compare_variants_orders_like_the_paper(tmp_path):
    """Figures 11-12: kL-tune removes most of the relaxation that k const shows."""
    from ase_msm.scenes import compare_variants, plot_variants

    network = random_network(box=(7.0, 7.0, 7.0), seed=3)
    reports = compare_variants(network, Material(K=100.0, nu=0.25))
    assert list(reports) == ["k const", "kL const", "kL-tune", "ikL-tune"]
    k, tuned = reports["k const"], reports["kL-tune"]
    assert tuned["S_kL"] < 0.1 * k["S_kL"]
    assert tuned["Delta_r_sigma"] < 0.2 * k["Delta_r_sigma"]
    assert tuned["Delta_t_eps_relaxed"] < 0.2 * k["Delta_t_eps_relaxed"]
    plot = tmp_path / "v.png"
    plot_variants([reports], plot)
    assert plot.stat().st_size > 1000
