"""membrane-nb figures draws one PNG per supported panel."""

import membrane_nb
from membrane_nb import cli
from membrane_nb.figures import draw
from membrane_nb.io import write_netcdf


def test_every_panel_is_drawn(tmp_path):
    ds = membrane_nb.run(
        {
            "model": {"N": 16, "delta": 0.2},
            "run": {"t_end": 20.0, "dt": 0.1, "realizations": 2},
            "observe": {
                "row_velocity": {"times": [10.0, 20.0]},
                "order_parameter": {"every": 2.0},
                "traction": {"layers": [3, 4], "times": [20.0]},
                "velocity_correlation": {"rows": [4, 12], "times": [20.0], "max_lag": 5},
                "snapshot": {"times": [20.0]},
            },
        }
    )
    path = write_netcdf(ds, tmp_path / "all.nc")
    written = draw(path, tmp_path / "fig")
    names = sorted(p.name for p in written)
    assert names == [
        "all_fig2a_row_velocity.png",
        "all_fig2b_phi_kymograph.png",
        "all_fig2c_Phi.png",
        "all_fig34_traction_t20.png",
        "all_fig5_cvv.png",
    ]
    assert all(p.stat().st_size > 5000 for p in written)


def test_missing_result_is_one_line(tmp_path, capsys):
    assert cli.main(["figures", str(tmp_path / "none.nc")]) == 2
    assert "no such file" in capsys.readouterr().err
