"""The rig's excitation set: defaults per input, a subset of the inputs."""

from __future__ import annotations

from ilctool.sim.rig.excitation import excitation_set


def test_excitation_set_for_a_subset_of_inputs():
    corrs = excitation_set(0, inputs=("a", "mu_dot"))
    assert [c.inputs for c in corrs] == [("a", "mu_dot")] * 3
    assert [c.r0.tolist() for c in corrs] == [[0.0, 0.0], [1.5, 0.0], [0.0, 0.45]]
