"""Measurement CSV cells and metadata are read as written, or refused.

``float()`` reads "1_0" as 10, fullwidth "１２" as 12 and Arabic-Indic "٣"
as 3; a repeated ``# key: value`` line used to overwrite the first one.
Each is now an error naming the row, line and column (or the line).
"""

import pytest

from radiometry.measurements import MeasurementError, parse_csv

HEADER = "theta_o,phi_o,theta_i,phi_i,f_r"


@pytest.mark.parametrize("cell", ["1_0", "１２", "٣", "0x10"])
def test_cells_that_float_would_reinterpret_are_refused(cell):
    with pytest.raises(MeasurementError, match=r"row 1 \(line 2\), column 'f_r': .* is not"):
        parse_csv(f"{HEADER}\n10,0,20,0,{cell}\n")


@pytest.mark.parametrize("cell, value", [("0.25", 0.25), ("+.5", 0.5), ("-1e-3", -1e-3), ("3.", 3.0),
                                         (" 2E+2 ", 200.0), ("7", 7.0)])
def test_plain_decimal_cells_read(cell, value):
    assert parse_csv(f"{HEADER}\n10,0,20,0,{cell}\n").value[0] == value


def test_a_repeated_metadata_key_is_an_error():
    text = f"# seed: 1\n# model: ggx\n# seed: 2\n{HEADER}\n10,0,20,0,0.3\n"
    with pytest.raises(MeasurementError, match=r"<text>: line 3: metadata key 'seed' given twice"):
        parse_csv(text)
    assert parse_csv(f"# seed: 1\n# model: ggx\n{HEADER}\n10,0,20,0,0.3\n").meta == {"seed": "1", "model": "ggx"}
