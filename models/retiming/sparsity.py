"""Sparsity patterns of the retiming QPs' matrices (CSC), built once per size:
the QP back-ends take a pattern and its values in storage order, so that a
solver set up for one pattern is only updated afterwards."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def _diag_pattern(m: int) -> sp.csc_matrix:
    """Sparsity pattern of an m x m diagonal matrix (data: the diagonal)."""
    return sp.csc_matrix((np.ones(m), np.arange(m), np.arange(m + 1)), shape=(m, m))


def _banded_pattern(m: int, b: int = 2) -> tuple[sp.csc_matrix, np.ndarray]:
    """Pattern of the upper triangle of an m x m symmetric band matrix of
    half-bandwidth ``b``, and the gather index that turns
    ``concatenate([diag, sup1, sup2, ...])`` into its data (column by column,
    rows ascending)."""
    offsets = np.cumsum([0] + [max(0, m - k) for k in range(b + 1)])  # start of band k in the concatenation
    rows, gather, indptr = [], [], [0]
    for c in range(m):
        for r in range(max(0, c - b), c + 1):
            k = c - r
            rows.append(r)
            gather.append(offsets[k] + r)
        indptr.append(len(rows))
    pattern = sp.csc_matrix((np.ones(len(rows)), np.array(rows, dtype=np.int64), np.array(indptr)), shape=(m, m))
    return pattern, np.array(gather, dtype=np.int64)


def _identity_row_pattern(m: int) -> sp.csc_matrix:
    """Pattern of ``[I_m; row]``; data order ``[1, row_0, 1, row_1, ...]``."""
    indices = np.empty(2 * m, dtype=np.int64)
    indices[0::2] = np.arange(m)
    indices[1::2] = m
    return sp.csc_matrix((np.ones(2 * m), indices, np.arange(0, 2 * m + 1, 2)), shape=(m + 1, m))


def identity_row_data(row: np.ndarray) -> np.ndarray:
    """The data of ``[I_m; row]`` in ``_identity_row_pattern``'s storage order."""
    data = np.ones(2 * row.size)
    data[1::2] = row
    return data


class SparsityPatterns(dict):
    """Sparsity patterns by (kind, m), built once."""

    def get_pattern(self, kind: str, m: int) -> sp.csc_matrix:
        key = (kind, m)
        p = self.get(key)
        if p is None:
            p = self[key] = {"diag": _diag_pattern, "banded": _banded_pattern,
                             "identity_row": _identity_row_pattern}[kind](m)
        return p

