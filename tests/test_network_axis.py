"""A sweep over the user's own graphs: the ``network`` axis (lmi_ptc.studies.networks)."""

import json

import pytest

from lmi_ptc import Network, design_output_feedback
from lmi_ptc.cli import main
from lmi_ptc.examples import paper_problem
from lmi_ptc.exceptions import GraphError, ModelError
from lmi_ptc.studies import read_journal, study_fingerprint, sweep

PB = paper_problem()
NETS = {"ring5": Network.ring(5), "star6": Network.star(6, pinned=(2,))}


def _c_by_hand(net, c1):
    """Theorem 3's c on the base problem with the graph put in by hand, per-follower values as
    every rebuilt network takes them (uniform delta_theta at the base's largest, largest rho)."""
    pb = PB.replace(network=net, delta_theta=float(PB.delta_theta.max()), rho=PB.rho.max(axis=0))
    return design_output_feedback(pb, c1=c1, kappa_a=0.001, strict=False).c


def _write_graphs(folder):
    """The two graphs of NETS as files of the three kinds, and a file the axis ignores."""
    folder.mkdir()
    ring = NETS["ring5"]
    (folder / "ring5.csv").write_text(
        "\n".join(",".join(f"{v:g}" for v in row) for row in ring.adjacency))
    star = NETS["star6"]
    (folder / "star6.json").write_text(json.dumps(star.to_dict()))
    (folder / "path3.edges").write_text("# a path\n0 1\n1 2 2.5\n")
    (folder / "notes.txt").write_text("not a graph")
    return folder


def test_a_dict_of_networks_is_swept_by_name():
    table = sweep(PB, {"network": NETS, "c1": [0.5, 0.9]}, ("c",), executor="serial",
                  progress=False)
    assert [(r["network"], r["N"], r["c1"]) for r in table] == [
        ("ring5", 5, 0.5), ("ring5", 5, 0.9), ("star6", 6, 0.5), ("star6", 6, 0.9)]
    for r in table:
        assert r["error"] is None
        assert r["c"] == pytest.approx(_c_by_hand(NETS[r["network"]], r["c1"]), rel=1e-9)


def test_a_folder_of_graph_files(tmp_path):
    folder = _write_graphs(tmp_path / "graphs")
    table = sweep(PB, {"network": str(folder)}, ("c",), executor="serial", progress=False)
    assert [(r["network"], r["N"]) for r in table] == [("path3", 3), ("ring5", 5), ("star6", 6)]
    path3 = Network.from_dict({"N": 3, "edges": [[0, 1, 1.0], [1, 2, 2.5]],
                               "pinning": [1.0, 0.0, 0.0]})
    for r, net in zip(table, (path3, NETS["ring5"], Network(NETS["star6"].adjacency,
                                                            NETS["star6"].pinning))):
        assert r["c"] == pytest.approx(_c_by_hand(net, 0.9), rel=1e-9)


def test_networkx_graphs_are_pinned_by_their_attribute():
    nx = pytest.importorskip("networkx")
    g = nx.cycle_graph(4)
    nx.set_node_attributes(g, {2: 0.5}, "pinning")
    table = sweep(PB, {"network": [g, nx.path_graph(3)]}, ("c",), executor="serial",
                  progress=False)
    assert [r["network"] for r in table] == ["network 1", "network 2"]
    pinned = Network.from_networkx(g, {2: 0.5})
    assert list(table)[0]["c"] == pytest.approx(_c_by_hand(pinned, 0.9), rel=1e-9)


def test_the_journal_holds_the_graph_and_resumes(tmp_path):
    """The fingerprint is of the graphs, not their names: the same name on another graph is
    another study; a finished journal resumes without recomputing."""
    journal = tmp_path / "j.jsonl"
    grid = {"network": NETS}
    first = sweep(PB, grid, ("c",), executor="serial", progress=False, journal=journal)
    again = sweep(PB, grid, ("c",), executor="serial", progress=False, journal=journal,
                  resume=True)
    assert [r["c"] for r in again] == [r["c"] for r in first]
    assert sorted(read_journal(journal)["rows"]) == [0, 1]
    other = {"ring5": Network.ring(5, weight=2.0), "star6": NETS["star6"]}
    assert study_fingerprint(PB, {"network": other}, ("c",)) != \
        study_fingerprint(PB, grid, ("c",))


@pytest.mark.parametrize("grid, error, match", [
    ({"network": NETS, "N": [4]}, ModelError, "cannot be combined with the axes \\['N'\\]"),
    ({"network": [Network.ring(4), Network.ring(4)], "c1": 0.5}, None, None),
    ({"network": {"a": "no_such_file.csv"}}, ModelError, "no_such_file.csv is not a file"),
    ({"network": [3.5]}, ModelError, "must be a Network, a networkx graph"),
])
def test_bad_network_axes_are_refused_before_any_row(grid, error, match, tmp_path):
    if error is None:   # two unnamed graphs: numbered, never confused
        table = sweep(PB, grid, ("c",), executor="serial", progress=False)
        assert [r["network"] for r in table] == ["network 1", "network 2"]
        return
    with pytest.raises(error, match=match):
        sweep(PB, grid, ("c",), executor="serial", progress=False)


def test_build_problem_refuses_a_graph_beside_an_axis_that_builds_one():
    from lmi_ptc.studies import build_problem
    from lmi_ptc.studies.networks import network_axis
    (value,) = network_axis([Network.ring(4)])
    assert build_problem(PB, {"network": value}).network == Network.ring(4)
    with pytest.raises(ModelError, match="cannot be combined with the axes \\['topology'\\]"):
        build_problem(PB, {"network": value, "topology": "ring"})


def test_bad_graph_files_name_the_file(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("0,1\n1,0,1\n")
    with pytest.raises(GraphError, match="bad.csv"):
        sweep(PB, {"network": str(bad)}, ("c",), executor="serial", progress=False)
    edges = tmp_path / "e.edges"
    edges.write_text("0 1 2 3\n")
    with pytest.raises(GraphError, match="e.edges, line 1"):
        sweep(PB, {"network": str(edges)}, ("c",), executor="serial", progress=False)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ModelError, match="holds no network file"):
        sweep(PB, {"network": str(empty)}, ("c",), executor="serial", progress=False)
    graphs = _write_graphs(tmp_path / "graphs")
    with pytest.raises(ModelError, match="one graph; .* holds 3"):
        sweep(PB, [{"network": str(graphs)}], ("c",), executor="serial", progress=False)
    table = sweep(PB, [{"network": NETS["ring5"]}], ("c",), executor="serial", progress=False)
    assert list(table)[0]["network"].startswith("network ") and list(table)[0]["N"] == 5
    good = tmp_path / "ring.json"
    good.write_text(json.dumps(Network.ring(3).to_dict()))
    with pytest.raises(ModelError, match="repeat"):
        sweep(PB, {"network": [str(good), str(good)]}, ("c",), executor="serial",
              progress=False)


def test_a_study_file_reads_its_graphs_relative_to_itself(tmp_path, capsys, strict_json):
    _write_graphs(tmp_path / "graphs")
    cfg = tmp_path / "study.toml"
    cfg.write_text('[problem]\nexample = "paper"\n[grid]\nnetwork = "graphs"\n'
                   '[sweep]\nmeasures = ["c"]\nexecutor = "serial"\n')
    out = tmp_path / "out"
    assert main(["sweep", str(cfg), "--out", str(out), "--quiet", "--json"]) == 0
    rows = strict_json(capsys.readouterr().out)["rows"]
    assert [(r["network"], r["N"]) for r in rows] == [("path3", 3), ("ring5", 5), ("star6", 6)]
    assert "network" in (out / "table.csv").read_text().splitlines()[0]
