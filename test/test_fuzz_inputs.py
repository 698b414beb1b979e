"""Mutated inputs never give a traceback nor change a file outside the output directory:
a bounded run of bench/fuzz_inputs.py (property-based, hypothesis; derandomized, so the same
mutations each run) over the shipped model and scenario, an efforts table and a signal."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import fuzz_inputs  # noqa: E402

# numpy's RuntimeWarning (an overflow, an invalid value) in a node is a line of noise on the user's terminal:
# none may come from a fuzzed input.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


EXAMPLES = 12  # per input file: enough to reach every refusal, few enough for the fast suite


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    w = tmp_path_factory.mktemp("fuzz")
    return w, {t.name: t for t in fuzz_inputs.targets(w)}


@pytest.mark.parametrize("name", ["model.yaml", "scenario.yaml", "efforts.csv", "signal.csv"])
def test_mutated_inputs_are_refused_cleanly(work, name):
    w, targets = work
    counts = fuzz_inputs.fuzz(targets[name], w, EXAMPLES)
    assert sum(counts.values()) >= EXAMPLES // 2  # hypothesis ran the mutations
    assert set(counts) <= {0, 1, 2}


def test_the_unmutated_inputs_are_accepted(work):
    """The properties above are not vacuous: each input, unchanged, runs through (exit 0)."""
    w, targets = work
    for t in targets.values():
        rc, err = t.run(w, [])
        assert rc == 0, (t.name, err)


@pytest.mark.parametrize("edits, words", [
    ([("value", 8, "*a", 0)], "anchors and aliases"),
    ([("value", 8, "2024-13-45", 1)], "cannot read '2024-13-45' as a timestamp"),
    ([("flip", 0, "", 8 * 300 + 7)], "scenario file"),
    ([("value", 8, "\x0f", 0)], "line 9: character 0x0f is not allowed in YAML"),  # found by the long run
])
def test_known_mutations_of_the_scenario(work, edits, words):
    w, targets = work
    rc, err = targets["scenario.yaml"].run(w, edits)
    assert rc == 2 and words in err, err
