"""benchmarks/kernel_bench.py: its baseline is pmarm_models of a git commit, from a worktree
made for the run and removed after; both kernels compute the 12 Section VI experiments alike."""
from __future__ import annotations

import subprocess

import pytest

from benchmarks import kernel_bench


def _worktrees() -> str:
    return subprocess.run(["git", "-C", str(kernel_bench.REPO), "worktree", "list"], capture_output=True,
                          text=True, check=True).stdout


def test_the_baseline_is_a_worktree_of_the_commit_removed_after():
    if not (kernel_bench.REPO / ".git").exists():
        pytest.skip("not a git checkout")
    with kernel_bench.baseline_tree() as (tree, commit):
        assert kernel_bench.BASELINE_REF.startswith(commit) or commit.startswith(kernel_bench.BASELINE_REF)
        assert (tree / "pmarm_models" / "reference.py").is_file() and str(tree) in _worktrees()
    assert not tree.exists() and str(tree) not in _worktrees()


def test_a_ref_that_does_not_exist_is_one_error():
    with pytest.raises(kernel_bench.BenchmarkError, match="git worktree add no-such-ref"):
        with kernel_bench.baseline_tree(ref="no-such-ref"):
            pass


@pytest.mark.slow
def test_one_round_times_both_kernels_and_finds_no_difference():
    res = kernel_bench.run(rounds=1)
    assert set(res["us_per_step_median"]) == {"baseline", "new"} and all(v > 0 for v in res["us_per_step_median"].values())
    assert len(res["experiments"]) == 12 and res["max_abs_difference"] == 0.0
    assert "new / baseline" in kernel_bench.report(res)
