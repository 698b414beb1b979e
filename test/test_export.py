"""export.TableWriter: a table used after it is finished refuses with its name; the file on disk stays whole."""
import numpy as np
import pytest

from handarm_ros.export import TableWriter, read_csv


def test_a_closed_table_refuses_rows_and_keeps_what_it_wrote(tmp_path):
    path = tmp_path / "x.csv"
    table = TableWriter(path, ["a", "b"])
    table.append([0.0, 0.5], [[1.0, 2.0], [3.0, 4.0]])
    assert table.close() == path
    with pytest.raises(ValueError, match=r"^the table .*x\.csv is closed$"):
        table.append([1.0], [[5.0, 6.0]])
    with pytest.raises(ValueError, match="is closed"):
        table.append_labels([1.0], [["p", "q"]])
    columns, data = read_csv(path)
    assert columns == ["t", "a", "b"]
    np.testing.assert_array_equal(data, [[0.0, 1.0, 2.0], [0.5, 3.0, 4.0]])
    assert table.rows == 2


def test_an_aborted_table_leaves_nothing_and_refuses_rows(tmp_path):
    path = tmp_path / "y.csv"
    table = TableWriter(path, ["a"])
    table.append([0.0], [[1.0]])
    table.abort()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="is closed"):
        table.append([1.0], [[2.0]])
