"""Every bad input of the foundation issue: exception type, message, and no change on rejection."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gsv


def snapshot(g: gsv.GSV):
    return (g.nodes, g.edges, dict(g._dependency_table()), g._version_key())


@pytest.fixture
def rover():
    g = gsv.BasisGSV("frames", gsv.Transform)
    g.add_edge("base", "rover", gsv.Transform.identity())
    g.add_edge("rover", "site", gsv.Transform.from_components([1, 0, 0]))
    g.add_node("island")
    return g


def test_error_hierarchy():
    assert issubclass(gsv.UnknownNodeError, KeyError)
    assert issubclass(gsv.NoPathError, LookupError)
    assert issubclass(gsv.TimelineRangeError, ValueError)
    assert issubclass(gsv.InvalidRelationshipError, ValueError)
    for e in (gsv.UnknownNodeError, gsv.NoPathError, gsv.TimelineRangeError,
              gsv.InvalidRelationshipError, gsv.TopologyError, gsv.UnknownEdgeError):
        assert issubclass(e, gsv.GSVError)
    assert issubclass(gsv.NotOnManifoldError, gsv.InvalidRelationshipError)


def test_unknown_node_suggests_and_lists(rover):
    with pytest.raises(gsv.UnknownNodeError) as e:
        rover.relationship("rovr", "site")
    msg = str(e.value)
    assert "Unknown node 'rovr'" in msg
    assert "did you mean 'rover'?" in msg
    assert "Known nodes: base, rover, site, island" in msg
    with pytest.raises(KeyError):
        rover.relationship("base", "nowhere")


def test_no_path_names_component_sizes(rover):
    with pytest.raises(gsv.NoPathError) as e:
        rover.relationship("base", "island")
    msg = str(e.value)
    assert "No path from 'base' to 'island'" in msg
    assert "'base' in one of 3 nodes" in msg and "'island' in one of 1 node)" in msg


def test_wrong_relationship_type_for_gsv(rover):
    before = snapshot(rover)
    with pytest.raises(gsv.InvalidRelationshipError,
                       match="holds Transform relationships; got Offset for edge rover→x"):
        rover.add_edge("rover", "x", gsv.Offset(1.0))
    with pytest.raises(gsv.InvalidRelationshipError, match="StateVariable"):
        rover.add_edge("rover", "x", np.eye(4))
    sv = gsv.StateVariable("volts", gsv.Offset)
    with pytest.raises(gsv.InvalidRelationshipError, match="state variable 'volts'"):
        rover.add_edge("rover", "x", sv)
    assert snapshot(rover) == before


def test_wrong_relationship_type_for_composite(rover):
    volts = gsv.BasisGSV("volts", gsv.Offset)
    with pytest.raises(gsv.InvalidRelationshipError,
                       match="'frames' holds Transform, 'volts' holds Offset"):
        gsv.CompositeGSV("all", [rover, volts])
    c = gsv.CompositeGSV("c", [rover])
    with pytest.raises(gsv.InvalidRelationshipError, match="holds Offset"):
        c.add_constituent(volts)
    assert c.constituents == (rover,)
    with pytest.raises(gsv.TopologyError, match="at least one"):
        gsv.CompositeGSV("empty", [])
    with pytest.raises(gsv.TopologyError, match="listed twice"):
        gsv.CompositeGSV("dup", [rover, rover])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_anywhere(bad):
    with pytest.raises(gsv.NonFiniteError, match="translation contains NaN or inf"):
        gsv.Transform.from_components([0, bad, 0])
    with pytest.raises(gsv.NonFiniteError, match="quaternion contains NaN or inf"):
        gsv.Transform.from_components([0, 0, 0], [0, 0, bad, 1])
    m = np.eye(4)
    m[2, 3] = bad
    with pytest.raises(gsv.NonFiniteError, match=r"index \(2, 3\)"):
        gsv.Transform.from_matrix(m)
    cov = np.eye(6)
    cov[1, 1] = bad
    with pytest.raises(gsv.NonFiniteError, match="covariance contains NaN or inf"):
        gsv.Transform.from_components([0, 0, 0], covariance=cov)
    with pytest.raises(gsv.NonFiniteError, match="Offset value"):
        gsv.Offset(bad)
    with pytest.raises(gsv.NonFiniteError, match="Offset variance"):
        gsv.Offset(1.0, bad)
    with pytest.raises(gsv.NonFiniteError, match="Link rate"):
        gsv.Link(bad)
    g = gsv.BasisGSV("v", gsv.Offset)
    a = g.add_edge("A", "B", gsv.Offset(1.0, 1.0))
    b = g.add_edge("A", "C", gsv.Offset(1.0, 1.0))
    with pytest.raises(gsv.NonFiniteError, match="cross_covariance"):
        g.set_dependency(a, b, bad)
    assert g.dependency(a, b) is None


def test_non_unit_quaternion_says_how_far_off():
    with pytest.raises(gsv.NotOnManifoldError, match=r"norm is off from 1 by 0\.2 "):
        gsv.Transform.from_components([0, 0, 0], [0, 0, 0, 1.2])
    # within tolerance: accepted and normalized
    t = gsv.Transform.from_components([0, 0, 0], [0, 0, 0, 1 + 1e-8])
    assert np.isclose(np.linalg.norm(t.as_quat()), 1.0, atol=1e-15)


def test_non_orthonormal_matrix_says_how_far_off():
    m = np.eye(4)
    m[0, 0] = 1.03
    with pytest.raises(gsv.NotOnManifoldError,
                       match=r"not orthonormal: max \|R\^T R - I\| = 0\.0609"):
        gsv.Transform.from_matrix(m)
    m = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(gsv.NotOnManifoldError, match="reflection"):
        gsv.Transform.from_matrix(m)
    m = np.eye(4)
    m[3, 0] = 0.5
    with pytest.raises(gsv.NotOnManifoldError, match=r"last row .* off by 0\.5"):
        gsv.Transform.from_matrix(m)


def test_covariance_not_symmetric_or_not_psd():
    c = np.eye(6) * 0.01
    c[0, 1] = 0.005
    with pytest.raises(gsv.CovarianceError, match="not symmetric"):
        gsv.Transform.from_components([0, 0, 0], covariance=c)
    c = np.diag([0.01, 0.01, 0.01, 0.01, 0.01, -0.5])
    with pytest.raises(gsv.CovarianceError,
                       match="not positive semi-definite: smallest eigenvalue -0.5"):
        gsv.Transform.from_components([0, 0, 0], covariance=c)
    with pytest.raises(gsv.CovarianceError, match=">= 0; got -1"):
        gsv.Offset(1.0, -1.0)
    batch = np.stack([np.eye(6), -np.eye(6)])
    with pytest.raises(gsv.CovarianceError, match=r"at batch index \(1,\)"):
        gsv.Transform.from_components(np.zeros((2, 3)), covariance=batch)


def test_dependency_making_joint_covariance_indefinite():
    g = gsv.BasisGSV("v", gsv.Offset)
    a = g.add_edge("A", "B", gsv.Offset(1.0, 0.01))
    b = g.add_edge("A", "C", gsv.Offset(1.0, 0.01))
    before = snapshot(g)
    with pytest.raises(gsv.CovarianceError, match="joint covariance of A→B .* and A→C"):
        g.set_dependency(a, b, 0.5)  # |cov| > sigma_a sigma_b
    assert snapshot(g) == before
    with pytest.raises(gsv.TopologyError, match="two different edges"):
        g.set_dependency(a, a, 0.0)


def test_wrong_shapes():
    with pytest.raises(gsv.ShapeError, match=r"expected shape \(\.\.\., 4, 4\), got \(3, 3\)"):
        gsv.Transform.from_matrix(np.eye(3))
    with pytest.raises(gsv.ShapeError, match=r"expected shape \(\.\.\., 3\), got \(2,\)"):
        gsv.Transform.from_components([1, 2])
    with pytest.raises(gsv.ShapeError, match=r"expected shape \(\.\.\., 4\), got \(3,\)"):
        gsv.Transform.from_components([1, 2, 3], [0, 0, 1])
    with pytest.raises(gsv.ShapeError, match=r"expected shape \(\.\.\., 6, 6\), got \(3, 3\)"):
        gsv.Transform.from_components([1, 2, 3], covariance=np.eye(3))
    with pytest.raises(gsv.ShapeError, match=r"expected shape \(\.\.\., 3\), got \(4,\)"):
        gsv.Transform.identity().apply([1, 2, 3, 4])
    g = gsv.BasisGSV("v", gsv.Offset)
    with pytest.raises(gsv.InvalidRelationshipError, match=r"expected shape \(1, 1\)"):
        g.set_dependency(g.add_edge("A", "B", gsv.Offset(1.0)), g.add_edge("B", "C",
                         gsv.Offset(1.0)), np.eye(2))
    with pytest.raises(gsv.ShapeError, match="array of numbers"):
        gsv.Transform.from_components("abc")


def test_mismatched_batch_shapes():
    a = gsv.Transform.from_components(np.zeros((3, 3)))
    b = gsv.Transform.from_components(np.zeros((2, 3)))
    with pytest.raises(gsv.BatchShapeError,
                       match=r"batch shapes \(3,\) and \(2,\) do not broadcast"):
        a @ b
    with pytest.raises(gsv.BatchShapeError, match="translation and rotation"):
        gsv.Transform.from_components(np.zeros((3, 3)), Rotation.random(2, rng=1))
    with pytest.raises(gsv.BatchShapeError, match=r"does not match the value's batch shape \(3,\)"):
        gsv.Transform.from_components(np.zeros((3, 3)), covariance=np.zeros((2, 6, 6)))
    with pytest.raises(gsv.BatchShapeError):
        a.apply(np.zeros((2, 3)))
    with pytest.raises(gsv.BatchShapeError):
        gsv.Offset(np.zeros(3), np.ones(2))


def test_batched_constant_edge_rejected(rover):
    before = snapshot(rover)
    with pytest.raises(gsv.InvalidRelationshipError, match=r"single value .* got batch shape"):
        rover.add_edge("rover", "x", gsv.Transform.from_components(np.zeros((2, 3))))
    with pytest.raises(gsv.InvalidRelationshipError, match="must be known"):
        rover.add_edge("rover", "x", gsv.Transform.unknown())
    assert snapshot(rover) == before


def test_self_edge(rover):
    before = snapshot(rover)
    with pytest.raises(gsv.TopologyError, match="self-edge 'rover'→'rover' rejected"):
        rover.add_edge("rover", "rover", gsv.Transform.identity())
    with pytest.raises(gsv.TopologyError, match="non-empty string"):
        rover.add_edge("", "rover", gsv.Transform.identity())
    with pytest.raises(gsv.TopologyError, match="non-empty string"):
        rover.add_edge(3, "rover", gsv.Transform.identity())
    assert snapshot(rover) == before


def test_removing_what_is_not_there(rover):
    e = rover.edges[0]
    rover.remove_edge(e)
    before = snapshot(rover)
    with pytest.raises(gsv.UnknownEdgeError, match=r"is not in GSV 'frames' \(already removed"):
        rover.remove_edge(e)
    other = gsv.BasisGSV("other", gsv.Transform)
    foreign = other.add_edge("a", "b", gsv.Transform.identity())
    with pytest.raises(gsv.UnknownEdgeError, match="a→b"):
        rover.remove_edge(foreign)
    with pytest.raises(gsv.UnknownNodeError, match="Unknown node 'mars'"):
        rover.remove_node("mars")
    assert snapshot(rover) == before


def test_accept_rejecting_everything():
    g = gsv.BasisGSV("v", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0))
    g.add_edge("A", "B", gsv.Offset(1.1))
    with pytest.raises(gsv.NoAcceptableDerivationError,
                       match="accept rejected all 2 derivations tried from 'A' to 'B'"):
        g.derivations("A", "B", accept=lambda d: False)


def test_bad_query_arguments():
    g = gsv.BasisGSV("v", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0))
    with pytest.raises(ValueError, match="n must be a positive integer"):
        g.derivations("A", "B", n=0)
    with pytest.raises(ValueError, match="max_paths"):
        g.derivations("A", "B", max_paths=0)
    with pytest.raises(gsv.InvalidRelationshipError, match="relation_type must be"):
        gsv.BasisGSV("bad", float)


def test_state_variable_bad_inputs():
    sv = gsv.StateVariable("shoulder", gsv.Transform)
    sv.update(1.0, gsv.Transform.identity())
    with pytest.raises(gsv.InvalidTimeError, match="not after the latest sample"):
        sv.update(1.0, gsv.Transform.identity())
    with pytest.raises(gsv.InvalidTimeError, match="finite"):
        sv.update(float("nan"), gsv.Transform.identity())
    with pytest.raises(gsv.InvalidRelationshipError, match="holds Transform values; got Offset"):
        sv.update(2.0, gsv.Offset(1.0))
    assert len(sv) == 1
    sv.update(3.0, gsv.Transform.identity())
    with pytest.raises(gsv.TimelineBackwardError,
                       match=r"t=0\.5 is before its coverage \[1\.0, 3\.0\]"):
        sv.at(0.5)
    with pytest.raises(gsv.TimelineForwardError, match="'shoulder': t=4.0 is after"):
        sv.at([2.0, 4.0])
    with pytest.raises(gsv.InvalidTimeError):
        sv.at(float("nan"))


@pytest.mark.parametrize("cls", [gsv.Transform, gsv.Offset, gsv.Gain, gsv.Link, gsv.Traversability])
def test_foreign_operands_follow_the_python_protocol(cls):
    """``@`` with something that is not a relationship is a TypeError on both sides (Python's
    operator protocol), never a numpy ValueError (a relationship is not an array)."""
    v = cls.identity()
    for junk in (np.zeros((4, 4)), np.zeros(3), None, 2.0):
        with pytest.raises(TypeError):
            v @ junk
        with pytest.raises(TypeError):
            junk @ v
