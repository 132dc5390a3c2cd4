"""Per-frame flags whose meaning every part of the package shares.

A tracker's per-frame info carries ``"flags"``. The ones in :data:`UNTRACKED_FLAGS` say the pose is
**not a measurement**: the method kept its prediction. The harness counts such frames
(``metrics.json`` "untracked_frames"), says so on the console and gives them score 0 in the BOP CSV.
"""

LOST = "lost"
"""The LiFT tracker could not place the object: it is out of sight (empty masks, no textured or
segmented object) or its best pose failed the model check (lift_nb/method/design.md#lost-frames)."""

NOT_VISIBLE = "object_not_visible"
"""With LOST: the frame shows no object (empty masks, a blank frame, nothing segmented)."""

FALLBACK_TO_PREDICTION = "fallback_to_prediction"
TOO_FEW_POINTS = "too_few_points"
REGISTRATION_ERROR = "registration_error"
"""The peers' (lift_nb.peers.common): no registration was possible on this frame."""

UNTRACKED_FLAGS = (FALLBACK_TO_PREDICTION, TOO_FEW_POINTS, REGISTRATION_ERROR, LOST)

__all__ = ["LOST", "NOT_VISIBLE", "FALLBACK_TO_PREDICTION", "TOO_FEW_POINTS", "REGISTRATION_ERROR", "UNTRACKED_FLAGS"]
