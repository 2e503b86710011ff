"""Closed-form verdicts for entity pairs whose intersection has a closed form.

Every function here has the pair-algorithm signature
``f(a, b, ctx) -> EntityPairResult | None`` and returns None ("not
applicable, use the general algorithm") whenever its assumptions do not hold,
never a guess. Each one accepts its two entities in either order (it finds
the roles by surface kind), so a swapped call gives the same verdict.

Conventions (those of :mod:`detector.core`):

* *colliding*: some point of one entity's material lies within
  ``ctx.tol.geometric`` of the other's material;
* *touching*: colliding, but without penetration — the surfaces only meet
  tangentially, within tolerance, at a boundary, or coincide;
* witness points and polylines are in world coordinates; polylines are
  sampled on the exact intersection curve and only when ``ctx.curves``.

Exactness. Every verdict is exact up to the tolerances: a pair is reported
colliding only if the surfaces meet within the tolerance, free only if they
are farther apart than the tolerance (or, for a plane's trimmed material,
farther than the boundary band of its (u, v) plane, which is the same length
``ctx.tol.geometric``). Pairs that are aligned (coaxial, perpendicular,
parallel) are recognized when the misalignment moves no surface point by
more than ``_ALIGN * ctx.tol.geometric``; anything less aligned is declined.

Trimmed planar material is tested exactly in its (u, v) plane: a circle or a
segment is cut at every parameter where it meets a boundary piece (segments,
the range rectangle's sides and circular arcs of the region and of its holes,
each by its closed-form intersection with the curve, plus the pieces' vertices
and closest approaches as extra cuts). Between two cuts the combined indicator
Π is constant, so Π at each cut and at each midpoint classifies the whole
curve; a midpoint inside the material by more than the band is a penetration.

Trimmed spheres and cylinders (fillets, corner patches: loops or partial
ranges, which the forms above decline) have two closed forms that never
guess: *core clearance* (:mod:`.cores`) proves a sphere or cylinder free of
any entity that stays farther than its radius plus ``tol`` from its centre
or axis segment, by exact supporting-plane bounds on a subdivision of the
other's rect; the *crossing witness* (:mod:`.witness`) finds an exact
intersection point of the untrimmed plane, sphere or cylinder surfaces
(generator lines, circles) in both materials at a clear crossing angle.
Either one declines whatever it cannot prove.

The package holds the closed forms and their table (:mod:`.forms`; the
table is exported here, for :mod:`detector.pairs`), the
planar-material classifier (:mod:`.planar_material`), the meridian-profile
kit of the coaxial form (:mod:`.profiles`) and their shared helpers
(:mod:`.common`).
"""

from .forms import CLOSED_FORMS, ClosedForm

__all__ = ["CLOSED_FORMS", "ClosedForm"]
