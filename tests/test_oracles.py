"""The test oracles of vian_jax.motion.x11 stand on their own: tests/x11_dense.py (dense matrices from
the rules) and tests/x13_oracle.py (the X-13 binary) take nothing from the code they check, and the
dense oracle reproduces the values the rules print (docs/x11.md) without that code.
"""

from __future__ import annotations

import ast
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import x11_dense

TESTS = Path(__file__).resolve().parent
ORACLES = ("x11_dense.py", "x13_oracle.py")
#: What an oracle may take from the package: the public entry point under test, nothing else.
ALLOWED = {"vian_jax.motion.x11:decompose"}


# ------------------------------------------------------------------------------------------------
# What the oracle modules import
# ------------------------------------------------------------------------------------------------
def package_imports(source: str, package: str = "vian_jax") -> list[str]:
    """What ``source`` takes from ``package``, at any depth: ``module`` for ``import module``,
    ``module:name`` for ``from module import name``, ``dynamic: ...`` for an import_module or
    __import__ call (whatever it names), ``relative: ...`` for a relative from-import."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.split(".")[0] == package]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                found.append(f"relative: {ast.unparse(node)}")
            elif (node.module or "").split(".")[0] == package:
                found += [f"{node.module}:{a.name}" for a in node.names]
        elif isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if name in ("import_module", "__import__"):
                found.append(f"dynamic: {ast.unparse(node)}")
    return found


@pytest.mark.parametrize("oracle", ORACLES)
def test_the_oracles_take_nothing_from_the_code_they_check(oracle):
    taken = set(package_imports((TESTS / oracle).read_text()))
    assert taken <= ALLOWED, f"{oracle} imports {sorted(taken - ALLOWED)} from vian_jax"


def test_the_import_finder_sees_every_shape():
    source = '''
import numpy as np
import vian_jax.motion.x11 as x11
from vian_jax.motion import x11
from vian_jax.motion.x11 import decompose, henderson_weights
from . import helpers


def late():
    import importlib
    from vian_jax.motion.reference import build
    return importlib.import_module("vian_jax.motion.x11")
'''
    assert package_imports(source) == [
        "vian_jax.motion.x11",
        "vian_jax.motion:x11",
        "vian_jax.motion.x11:decompose",
        "vian_jax.motion.x11:henderson_weights",
        "relative: from . import helpers",
        "vian_jax.motion.reference:build",
        "dynamic: importlib.import_module('vian_jax.motion.x11')",
    ]
    assert set(package_imports(source)) - ALLOWED and not package_imports("import numpy\nfrom x import y\n")


# ------------------------------------------------------------------------------------------------
# The dense oracle against the values and formulas the rules print (no vian_jax involved)
# ------------------------------------------------------------------------------------------------
def _henderson_closed_form(length: int) -> list[Fraction]:
    """Section 4.1's closed form, exactly."""
    m = Fraction(length + 3, 2)
    den = 8 * m * (m * m - 1) * (4 * m * m - 1) * (4 * m * m - 9) * (4 * m * m - 25)
    lags = range(-(length // 2), length // 2 + 1)
    return [315 * ((m - 1) ** 2 - j * j) * (m * m - j * j) * ((m + 1) ** 2 - j * j) * (3 * m * m - 16 - 11 * j * j) / den
            for j in lags]


def test_henderson_s_definition_gives_the_closed_form_exactly():
    for length in range(3, 42, 2):
        assert list(x11_dense.henderson_exact(length)) == _henderson_closed_form(length), f"H{length}"


def test_henderson_weights_match_the_hand_values():
    # docs/x11.md section 4.1: H5 and H13, centre first; H3 is the identity.
    np.testing.assert_allclose(x11_dense.henderson_weights(5)[2:], [0.55944, 0.29371, -0.07343], atol=5.1e-6)
    h13 = x11_dense.henderson_weights(13)[6:]
    np.testing.assert_allclose(h13, [0.24006, 0.21434, 0.14736, 0.06549, 0.0, -0.02786, -0.01935], atol=5.1e-6)
    np.testing.assert_array_equal(x11_dense.henderson_weights(3), [0.0, 1.0, 0.0])


def test_musgrave_least_squares_gives_the_closed_form_and_the_classic_table():
    for length, m, ic in [(13, 7, 3.5), (13, 12, 3.5), (23, 15, 4.5), (9, 5, 1.0), (5, 3, 0.001), (5, 4, 0.001)]:
        c = x11_dense.henderson_exact(length)
        r = 4 / (x11_dense.PI * Fraction(ic) ** 2)
        d1 = sum(c[m:])
        d2 = sum((j - Fraction(m + 1, 2)) * c[j - 1] for j in range(m + 1, length + 1))
        closed = [c[i - 1] + d1 / m + d2 * r * (i - Fraction(m + 1, 2)) / (1 + r * m * (m - 1) * (m + 1) / 12)
                  for i in range(1, m + 1)]
        assert list(x11_dense.musgrave_exact(c, m, ic)) == closed, (length, m, ic)
    expected = [-0.09186, -0.05811, 0.01202, 0.11977, 0.24390, 0.35315, 0.42113]
    np.testing.assert_allclose(x11_dense.musgrave_weights(13, 7, 3.5), expected, atol=5.1e-6)


def test_henderson_matrix_ends_and_the_7_term_rule():
    mat = x11_dense.henderson_matrix(30, 13, 3.5, False)
    np.testing.assert_allclose(mat[-1, -7:], [-0.09186, -0.05811, 0.01202, 0.11977, 0.24390, 0.35315, 0.42113],
                               atol=5.1e-6)
    np.testing.assert_array_equal(mat[0, :7], mat[-1, -7:][::-1])
    np.testing.assert_allclose(mat.sum(axis=1), 1.0, atol=1e-14)
    seven = x11_dense.henderson_matrix(30, 7, 4.5, False)  # H5 next to the ends, H5 ends with Tic 0.001
    np.testing.assert_array_equal(seven[2, :5], x11_dense.henderson_weights(5))
    np.testing.assert_array_equal(seven[-1, -3:], x11_dense.musgrave_weights(5, 3, 0.001))
    np.testing.assert_array_equal(seven[3, :7], x11_dense.henderson_weights(7))


def test_moving_averages_have_the_printed_weights():
    np.testing.assert_allclose(x11_dense.ma_matrix(30, 12)[6, :13], np.r_[1, [2] * 11, 1] / 24, atol=1e-16)
    np.testing.assert_allclose(x11_dense.ma_matrix(20, 4)[2, :5], [1 / 8, 1 / 4, 1 / 4, 1 / 4, 1 / 8], atol=1e-16)
    np.testing.assert_allclose(x11_dense.ma_matrix(20, 7)[3, :7], np.full(7, 1 / 7), atol=1e-16)
    assert not x11_dense.ma_matrix(30, 12)[:6].any() and not x11_dense.ma_matrix(30, 12)[-6:].any()
    for name, central in [("s3x3", [1, 2, 3, 2, 1]), ("s3x5", [1, 2, 3, 3, 3, 2, 1]),
                          ("s3x9", [1, 2] + [3] * 7 + [2, 1]), ("s3x15", [1, 2] + [3] * 13 + [2, 1])]:
        w = x11_dense.column_filter(40, name)
        np.testing.assert_allclose(w[20, 20 - len(central) // 2 : 21 + len(central) // 2],
                                   np.array(central) / sum(central), atol=1e-16, err_msg=name)


def test_column_filter_end_rows_as_printed():
    w = x11_dense.column_filter(5, "s3x3")
    np.testing.assert_allclose(w[0, :3], np.array([11, 11, 5]) / 27, atol=1e-16)
    np.testing.assert_allclose(w[1, :4], np.array([0.7, 1, 0.7, 0.3]) / 2.7, atol=1e-16)
    np.testing.assert_allclose(w[-2, 1:], np.array([0.3, 0.7, 1, 0.7]) / 2.7, atol=1e-16)
    w = x11_dense.column_filter(9, "s3x5")
    np.testing.assert_allclose(w[2, :6], np.array([9, 13, 13, 13, 8, 4]) / 60, atol=1e-16)
    np.testing.assert_allclose(w[-1, -4:], np.array([9, 17, 17, 17]) / 60, atol=1e-16)
    np.testing.assert_allclose(x11_dense.column_filter(5, "s3x5")[2], np.full(5, 0.2), atol=1e-16)
    row1 = np.array([0.246, 0.221, 0.197, 0.173, 0.112, 0.051])
    np.testing.assert_allclose(x11_dense.column_filter(12, "s3x9")[0, :6], row1 / row1.sum(), atol=1e-16)
    np.testing.assert_allclose(x11_dense.column_filter(7, "s3x9")[3], np.full(7, 1 / 7), atol=1e-16)
    row8 = np.r_[0.04889, [0.07111] * 4, [0.06667] * 9, 0.04444, 0.02220]
    np.testing.assert_allclose(x11_dense.column_filter(30, "s3x15")[-8, -16:], row8[::-1] / row8.sum(), atol=1e-16)
    np.testing.assert_array_equal(x11_dense.column_filter(19, "s3x15"), np.full((19, 19), 1 / 19))
    np.testing.assert_allclose(x11_dense.column_filter(6, "s3x1")[0, :2], [0.61, 0.39], atol=1e-16)
    for name in ("s3x1", "s3x3", "s3x5", "s3x9", "s3x15", "stable"):
        for k in range(5, 45):
            np.testing.assert_allclose(x11_dense.column_filter(k, name).sum(axis=1), 1.0, atol=1e-14)


def test_seasfilt_of_a_periodic_pattern_is_the_pattern_less_its_mean():
    # A fixed seasonal pattern passes every column filter unchanged (each row sums to 1) and the
    # centring removes its mean, the same for every filter.
    n, p = 96, 12
    pattern = np.sin(2 * np.pi * np.arange(p) / p) + np.cos(4 * np.pi * np.arange(p) / p + 0.5) + 3.0
    x = pattern[np.arange(n) % p]
    for seasonal in ("s3x3", "s3x5", "s3x9", "stable", "msr"):
        for lo, hi, stage in ((6, n - 7, 1), (0, n - 1, 2)):
            out = x11_dense.seasfilt_matrix(n, p, seasonal, lo, hi, stage) @ x
            np.testing.assert_allclose(out[lo : hi + 1], x[lo : hi + 1] - 3.0, atol=1e-12, err_msg=seasonal)
            assert not out[:lo].any() and not out[hi + 1 :].any()


def test_extension_copies_one_year_inwards():
    ext = x11_dense.extend_matrix(30, 12)
    np.testing.assert_array_equal(ext @ np.arange(30.0), np.r_[np.arange(12, 18), np.arange(6, 24), np.arange(12, 18)])
