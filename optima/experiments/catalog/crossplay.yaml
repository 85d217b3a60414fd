title: "Crossplay: the baseline policy and the safe-distance + right-of-way policy in one scene (PPO-CTDE)"
description: >
  The default recipe trained twice: without the paper's safe-distance and right-of-way terms (baseline) and
  with them (safe, the default). Each chosen policy is evaluated alone, then both drive one scene half and
  half (the groups dealt out at random every episode, the same episode seeds), so that the table shows how a
  policy's success and contacts change beside the other kind, and how many contacts happen between the two.
  The paper's future work names heterogeneous policies; it has no such table.
budget: 20M
variants:
  baseline: {scenario.safe_distance: false, scenario.right_of_way: false}
  safe: {scenario.safe_distance: true, scenario.right_of_way: true}
mixes:
  half_and_half: {baseline: 0.5, safe: 0.5}
