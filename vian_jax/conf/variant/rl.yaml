# @package _global_
# RL, the paper's baseline: the same training on the raw (scaled, no X-11) trajectories, played in
# time (the clip's own cycles one after another; reference.index defaults to time for this variant).
variant: rl
