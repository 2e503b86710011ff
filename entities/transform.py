"""The one rigid-transform type of cadlink.

A :class:`Transform` maps points of a child frame into its parent frame,
``x_parent = R @ x_child + t``. Entities are placed in their solid by one,
solids in the world by another; composition reads like matrix products:
``world_from_entity = world_from_solid @ solid_from_entity``.
Rotations are built with :mod:`scipy.spatial.transform` and stored as
matrices so that applying a transform to many points is one matrix product.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import GeometryError

__all__ = ["Transform"]

_EYE = np.eye(3)
_W = np.array([0.0, 0.0, 0.0, 1.0])
_ORTHONORMAL = 1e-9 + 1e-5 * _EYE     # np.allclose(R @ R.T, I, atol=1e-9)


def _close(a: np.ndarray, b: np.ndarray, atol: float, rtol: float = 1e-5) -> bool:
    """``np.allclose`` for finite arrays, at a fraction of its cost on 3x3s."""
    return bool((np.abs(a - b) <= atol + rtol * np.abs(b)).all())


class Transform:
    """A rigid motion ``x -> R x + t`` (rotation, then translation).

    Parameters
    ----------
    rotation : (3, 3) array_like or scipy Rotation, optional
        A proper rotation; identity when omitted.
    translation : (3,) array_like, optional
        Zero when omitted.
    """

    __slots__ = ("_R", "_t")

    def __init__(self, rotation=None, translation: Sequence[float] | None = None):
        if rotation is None:
            R = np.eye(3)
        elif isinstance(rotation, Rotation):
            R = rotation.as_matrix()
        else:
            R = np.array(rotation, dtype=float)
            if R.shape != (3, 3) or not np.all(np.isfinite(R)):
                raise GeometryError("rotation must be a finite 3x3 matrix", "rotation")
            if not (np.abs(R @ R.T - _EYE) <= _ORTHONORMAL).all() or np.linalg.det(R) < 0:
                raise GeometryError("rotation must be orthonormal with determinant +1",
                                    "rotation")
        t = np.zeros(3) if translation is None else np.array(translation, dtype=float)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise GeometryError("translation must be 3 finite numbers", "translation")
        self._R = R
        self._t = t
        self._R.flags.writeable = False
        self._t.flags.writeable = False

    # construction -----------------------------------------------------------
    @classmethod
    def identity(cls) -> Transform:
        """The identity motion (one shared instance: transforms are immutable)."""
        return _IDENTITY

    @classmethod
    def from_matrix(cls, matrix) -> Transform:
        """From a 4x4 homogeneous matrix acting on column vectors."""
        M = np.asarray(matrix, dtype=float)
        if M.shape != (4, 4) or not _close(M[3], _W, 1e-8):
            raise GeometryError("expected a 4x4 rigid homogeneous matrix", "matrix")
        return cls(M[:3, :3], M[:3, 3])

    @classmethod
    def polar(cls, matrix, tol: float = 1e-6) -> tuple[Transform, np.ndarray]:
        """A 4x4 affine matrix split as rigid motion times stretch,
        ``M = [R t] @ [K 0]`` with ``K`` symmetric positive definite (the
        polar decomposition: ``R`` the rotation nearest ``M``'s linear part);
        ``K`` within ``tol`` of the identity is returned as the identity
        (float-precision transforms are rigid).

        Raises
        ------
        GeometryError
            For a non-finite, non-affine, singular or mirrored matrix.
        """
        M = np.asarray(matrix, dtype=float)
        if (M.shape != (4, 4) or not np.all(np.isfinite(M))
                or not _close(M[3], _W, 1e-9, 0.0)
                or np.linalg.det(M[:3, :3]) <= 1e-300):
            raise GeometryError("expected a finite 4x4 affine matrix that neither mirrors nor "
                                "collapses space", "matrix")
        R = M[:3, :3]
        if _close(R @ R.T, _EYE, 1e-14, 0.0):   # rigid to round-off: its own polar factor
            return cls._raw(R, M[:3, 3]), np.eye(3)
        U, S, Vt = np.linalg.svd(R)
        K = (Vt.T * S) @ Vt
        if _close(K, _EYE, tol, 0.0):
            K = np.eye(3)
        return cls._raw(U @ Vt, M[:3, 3]), K   # a proper rotation: det M > 0

    @classmethod
    def from_translation(cls, translation: Sequence[float]) -> Transform:
        """A pure translation."""
        return cls(None, translation)

    @classmethod
    def from_rotvec(cls, rotvec: Sequence[float], translation=None) -> Transform:
        """Rotation about ``rotvec`` by its norm (radians), then a translation."""
        return cls(Rotation.from_rotvec(rotvec), translation)

    @classmethod
    def from_euler(cls, seq: str, angles, degrees: bool = False, translation=None) -> Transform:
        """Euler angles as in :meth:`scipy.spatial.transform.Rotation.from_euler`."""
        return cls(Rotation.from_euler(seq, angles, degrees=degrees), translation)

    @classmethod
    def from_frame(cls, origin, z_axis, x_hint=None) -> Transform:
        """A frame at ``origin`` whose local z axis is ``z_axis``.

        The local x axis is ``x_hint`` made orthogonal to z (any orthogonal
        direction when omitted). Handy for placing axisymmetric surfaces.
        """
        z = np.asarray(z_axis, dtype=float)
        n = np.linalg.norm(z)
        if not np.isfinite(n) or n == 0:
            raise GeometryError("axis must be a non-zero vector", "axis")
        z = z / n
        if x_hint is None:
            x_hint = [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0]
        x = np.asarray(x_hint, dtype=float)
        x = x - z * (x @ z)
        if np.linalg.norm(x) < 1e-12:
            raise GeometryError("x_hint is parallel to the axis", "x_hint")
        x = x / np.linalg.norm(x)
        y = np.cross(z, x)
        return cls(np.column_stack([x, y, z]), origin)

    # access ----------------------------------------------------------------
    @property
    def matrix3(self) -> np.ndarray:
        """The (3, 3) rotation matrix (read-only)."""
        return self._R

    @property
    def translation(self) -> np.ndarray:
        """The (3,) translation (read-only)."""
        return self._t

    @property
    def rotation(self) -> Rotation:
        """The rotation as a scipy :class:`~scipy.spatial.transform.Rotation`."""
        return Rotation.from_matrix(self._R)

    def as_matrix(self) -> np.ndarray:
        """The 4x4 homogeneous matrix."""
        M = np.eye(4)
        M[:3, :3] = self._R
        M[:3, 3] = self._t
        return M

    @property
    def is_identity(self) -> bool:
        """True for the identity motion (exactly)."""
        return bool(np.array_equal(self._R, np.eye(3)) and not self._t.any())

    # action ----------------------------------------------------------------
    def apply(self, points) -> np.ndarray:
        """Map points ``(..., 3)`` from the child frame to the parent frame."""
        p = np.asarray(points, dtype=float)
        return p @ self._R.T + self._t

    def apply_vector(self, vectors) -> np.ndarray:
        """Rotate direction vectors ``(..., 3)`` (derivatives, normals)."""
        return np.asarray(vectors, dtype=float) @ self._R.T

    def inverse(self) -> Transform:
        """The inverse motion."""
        Rt = self._R.T
        return Transform._raw(Rt, -(Rt @ self._t))

    def __matmul__(self, other: Transform) -> Transform:
        """Composition: ``(self @ other).apply(x) == self.apply(other.apply(x))``."""
        if not isinstance(other, Transform):
            return NotImplemented
        return Transform._raw(self._R @ other._R, self._R @ other._t + self._t)

    @classmethod
    def _raw(cls, R: np.ndarray, t: np.ndarray) -> Transform:
        obj = cls.__new__(cls)
        obj._R = np.array(R, dtype=float)
        obj._t = np.array(t, dtype=float)
        obj._R.flags.writeable = False
        obj._t.flags.writeable = False
        return obj

    def isclose(self, other: Transform, atol: float = 1e-12) -> bool:
        """True when both motions agree to ``atol`` entry-wise."""
        return _close(self._R, other._R, atol) and _close(self._t, other._t, atol)

    def __repr__(self) -> str:
        rv = np.round(self.rotation.as_rotvec(), 12).tolist()
        return f"Transform(rotvec={rv}, translation={np.round(self._t, 12).tolist()})"


_IDENTITY = Transform()
