"""A frame the LiFT tracker marks lost is an untracked frame for the harness too (one vocabulary)."""

from lift_nb.harness.run import UNTRACKED_FLAGS, untracked_reasons


def test_lost_counts_as_untracked_and_plain_flags_do_not():
    assert "lost" in UNTRACKED_FLAGS
    assert untracked_reasons({"flags": ["lost", "motion_far_from_prior"]}) == ["lost"]
    assert untracked_reasons({"flags": ["recovered", "segmentation_fallback"]}) == []
    assert untracked_reasons({"registered": False}) == ["not_registered"]
