"""fem.output.write_point_xdmf: a point cloud's time series reads back through meshio with its values."""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from fem.errors import SettingsError
from fem.output import write_point_xdmf


def test_a_point_cloud_reads_back_with_its_scalars_tensors_and_displacement(tmp_path):
    rng = np.random.default_rng(3)
    points, u = rng.random((5, 2)), rng.random((2, 5, 2))
    scalar, tensor = rng.random((2, 5)), rng.random((2, 5, 2, 2))
    path = write_point_xdmf(tmp_path / "cloud.xdmf", points, [0.0, 0.5], u, {"e": scalar, "F": tensor, "s": tensor})
    assert path.with_suffix(".h5").is_file()
    with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
        read_points, cells = reader.read_points_cells()
        steps = [reader.read_data(k) for k in range(reader.num_steps)]
    np.testing.assert_array_equal(read_points, np.column_stack([points, np.zeros(5)]))
    assert cells[0].type == "vertex" and cells[0].data.ravel().tolist() == list(range(5))
    assert [t for t, _, _ in steps] == [0.0, 0.5]
    for k, (_, data, _) in enumerate(steps):
        np.testing.assert_array_equal(data["displacement"][:, :2], u[k])
        np.testing.assert_array_equal(data["e"], scalar[k])
        full = data["F"].reshape(5, 3, 3)
        np.testing.assert_array_equal(full[:, :2, :2], tensor[k])
        assert np.all(full[:, 2, 2] == 1.0) and np.all(data["s"].reshape(5, 3, 3)[:, 2, 2] == 0.0)


def test_a_field_of_the_wrong_shape_is_refused(tmp_path):
    with pytest.raises(SettingsError, match=r"point_fields\['e'\] has shape \(2, 4\)"):
        write_point_xdmf(tmp_path / "c.xdmf", np.zeros((5, 2)), [0, 1], np.zeros((2, 5, 2)), {"e": np.zeros((2, 4))})
    with pytest.raises(SettingsError, match="displacement"):
        write_point_xdmf(tmp_path / "c.xdmf", np.zeros((5, 2)), [0, 1], np.zeros((1, 5, 2)))
