"""A fixed sparsity pattern built from dense blocks, with index maps for fast updates.

OSQP keeps its factorisation structure when only the values of P and A change
(`update(Px=..., Ax=...)`), which requires the pattern to stay exactly the same. Blocks
are declared once (every entry of a block is structurally present even when its value
is zero); `finalize()` sorts the entries into CSC order and gives each block an index
array into the CSC data vector, so a new block value is a single fancy-index assignment.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class SparsePattern:
    def __init__(self, n_rows: int, n_cols: int, upper_triangular: bool = False) -> None:
        self.shape = (n_rows, n_cols)
        self.upper = upper_triangular
        self._rows: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._blocks: list[tuple[int, tuple[int, ...]]] = []   # (offset into the entry list, shape)
        self._n = 0
        self._perm: np.ndarray | None = None
        self.indices: np.ndarray | None = None
        self.indptr: np.ndarray | None = None

    def add(self, rows: np.ndarray, cols: np.ndarray) -> int:
        """Declare entries at broadcast (rows, cols); returns a block handle."""
        if self._perm is not None:
            raise RuntimeError("pattern already finalized")
        r, c = np.broadcast_arrays(np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64))
        if self.upper and np.any(r > c):
            raise ValueError("entry below the diagonal in an upper-triangular pattern")
        if r.size and (r.min() < 0 or c.min() < 0 or r.max() >= self.shape[0] or c.max() >= self.shape[1]):
            raise ValueError("entry outside the matrix")
        self._rows.append(r.ravel())
        self._cols.append(c.ravel())
        self._blocks.append((self._n, r.shape))
        self._n += r.size
        return len(self._blocks) - 1

    def add_dense(self, row0: int, col0: int, n_rows: int, n_cols: int) -> int:
        rows = row0 + np.arange(n_rows)[:, None]
        cols = col0 + np.arange(n_cols)[None, :]
        return self.add(rows, cols)

    def finalize(self) -> None:
        rows = np.concatenate(self._rows) if self._rows else np.zeros(0, np.int64)
        cols = np.concatenate(self._cols) if self._cols else np.zeros(0, np.int64)
        order = np.lexsort((rows, cols))               # CSC: by column, then row
        r_sorted, c_sorted = rows[order], cols[order]
        dup = (np.diff(r_sorted) == 0) & (np.diff(c_sorted) == 0)
        if np.any(dup):
            k = int(np.argmax(dup))
            raise ValueError(f"entry ({r_sorted[k]}, {c_sorted[k]}) declared twice")
        self._perm = np.empty_like(order)
        self._perm[order] = np.arange(order.size)       # entry number -> CSC data position
        self.indices = r_sorted.astype(np.int64)
        self.indptr = np.searchsorted(c_sorted, np.arange(self.shape[1] + 1)).astype(np.int64)

    @property
    def nnz(self) -> int:
        return self._n

    def index(self, block: int) -> np.ndarray:
        """CSC data positions of a block's entries, shaped like the block."""
        offset, shape = self._blocks[block]
        size = int(np.prod(shape))
        return self._perm[offset:offset + size].reshape(shape)

    def matrix(self, data: np.ndarray) -> sp.csc_matrix:
        """The CSC matrix with this pattern and `data` (explicit zeros kept)."""
        return sp.csc_matrix((np.asarray(data, dtype=float), self.indices, self.indptr), shape=self.shape)
