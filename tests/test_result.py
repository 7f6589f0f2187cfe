import numpy as np
from conftest import triangle

from vsform.result import formation_index, load_result
from vsform.sim.run import simulate


def test_save_load_roundtrip_and_csv(tmp_path):
    res = simulate(triangle("dynamic", duration=2.0))
    path = res.save(tmp_path / "r.nc")
    back = load_result(path)
    for name in ("t", "pose", "velocity", "desired", "desired_velocity", "error", "place", "force", "velocity_error"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert back.names == res.names and back.law == "dynamic"
    assert back.scenario == res.scenario
    res.write_csv(tmp_path / "csv")
    lines = (tmp_path / "csv" / "trajectory.csv").read_text().splitlines()
    assert lines[0] == "t,robot,x,y,theta,v,omega,xe,ye,thetae"
    assert len(lines) == 1 + res.n_t * res.n_robots
    row = lines[1 + 3 * 4 + 1].split(",")  # t index 4, robot 2
    assert float(row[0]) == res.t[4] and row[1] == "2"
    assert float(row[2]) == res.pose[4, 1, 0]
    idx = np.loadtxt(tmp_path / "csv" / "index.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(idx[:, 1], formation_index(res))
    ds = res.to_xarray()
    assert ds["pose"].dims == ("time", "robot", "pose_component")
    assert not list(tmp_path.glob(".*tmp"))
