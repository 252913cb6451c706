"""Bad input to rtemu.ident gives a ValueError-derived error naming the argument and value."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rtemu.errors import DataFileError, InputError
from rtemu.ident import Rls, identify, make_structure
from rtemu.ident.data import read_io_csv

ARMA = make_structure("arma")
N = 50
U = np.linspace(-1.0, 1.0, N)
Y = np.cos(U)


def _with(array: np.ndarray, index: int, value: float) -> np.ndarray:
    out = array.copy()
    out[index] = value
    return out


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: make_structure("armx"), r"kind: expected one of arma, .*got 'armx'"),
        (lambda: make_structure(3), r"kind: .*got 3"),
        (lambda: make_structure("arma", na=0), r"na: expected an integer >= 1, got 0"),
        (lambda: make_structure("arma", nb=-1), r"nb: expected an integer >= 1, got -1"),
        (lambda: make_structure("arma", nk=0), r"nk: expected an integer >= 1, got 0"),
        (lambda: make_structure("arma", nc=-1), r"nc: expected an integer >= 0, got -1"),
        (lambda: make_structure("armax", nc=0), r"nc: expected an integer >= 1, got 0"),
        (lambda: make_structure("harmax", m=0), r"m: expected an integer >= 1, got 0"),
        (lambda: make_structure("varmax", m=0), r"m: expected an integer >= 1, got 0"),
        (lambda: make_structure("arma", na=1.5), r"na: expected an integer >= 1, got 1.5"),
        (lambda: make_structure("arma", na=True), r"na: expected an integer >= 1, got True"),
        (lambda: identify(ARMA, U, Y[:-1]), r"u, y: expected equal lengths, got len\(u\)=50 "
                                            r"and len\(y\)=49"),
        (lambda: identify(ARMA, _with(U, 7, np.nan), Y), r"u: expected finite values, found nan "
                                                         r"at index 7"),
        (lambda: identify(ARMA, U, _with(Y, 3, np.inf)), r"y: expected finite values, found inf "
                                                         r"at index 3"),
        (lambda: identify(ARMA, U, Y, forgetting=0.0), r"forgetting: expected a number in "
                                                       r"\(0, 1\], got 0.0"),
        (lambda: identify(ARMA, U, Y, forgetting=1.01), r"forgetting: .*got 1.01"),
        (lambda: identify(ARMA, U, Y, forgetting=np.nan), r"forgetting: .*got nan"),
        (lambda: identify(ARMA, U, Y, forgetting="x"), r"forgetting: .*got 'x'"),
        (lambda: identify(ARMA, U, Y, p0=0.0), r"p0: expected a finite number > 0, got 0.0"),
        (lambda: identify(ARMA, U, Y, p0=-5), r"p0: .*got -5"),
        (lambda: identify(ARMA, U, Y, max_trace=np.inf), r"max_trace: .*got inf"),
        (lambda: identify(ARMA, U[:5], Y[:5]), r"u, y: ARMA\(.*\) needs at least 8 samples, "
                                               r"got 5"),
        (lambda: identify(ARMA, U, Y, theta0=[1.0]), r"theta0: expected shape \(4,\) for "
                                                     r"ARMA.*got \(1,\)"),
        (lambda: identify(ARMA, U.reshape(5, 10), Y), r"u: expected a 1-D array, got shape "
                                                      r"\(5, 10\)"),
        (lambda: identify("arma", U, Y), r"structure: expected a Structure .*got 'arma'"),
        (lambda: Rls(ARMA, forgetting=-0.5), r"forgetting: .*got -0.5"),
        (lambda: Rls(ARMA).update(np.nan, 1.0), r"u_k: expected a finite number, got nan"),
        (lambda: Rls(ARMA).update(1.0, np.inf), r"y_k: expected a finite number, got inf"),
    ],
)
def test_bad_arguments(call, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        call()
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", r"expected a header row .* the file is empty"),
        ("a,b\n1,2\n", r"expected columns u,y or u1,y1,u2,y2,..., found a, b"),
        ("u1,y1,u2\n1,2,3\n", r"column y2 is missing \(found u1, y1, u2\)"),
        ("u,y\n", r"expected data rows after the header, found none"),
        ("u,y\n1,2\n1,x\n", r"line 3, column y: expected a number, found 'x'"),
        ("u,y\n1,2\nnan,1\n", r"line 3, column u: expected a finite number, found nan"),
        ("u,y\n1,2\n3\n", r"line 3, column y: expected a number, found '<missing>'"),
    ],
)
def test_bad_csv(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "data.csv"
    path.write_text(text)
    with pytest.raises(DataFileError, match=match) as info:
        read_io_csv(path)
    assert str(path) in str(info.value)


def test_missing_csv_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match=r"nope.csv: cannot read the data file"):
        read_io_csv(tmp_path / "nope.csv")


def test_csv_pairs_in_joint_order_and_other_columns_ignored(tmp_path: Path) -> None:
    path = tmp_path / "data.csv"
    path.write_text("t,y2,u2,u1,y1\n0,1,2,3,4\n1,5,6,7,8\n")
    got = read_io_csv(path)
    assert list(got) == ["1", "2"]
    np.testing.assert_array_equal(got["2"][0], [2.0, 6.0])
    np.testing.assert_array_equal(got["1"][1], [4.0, 8.0])
