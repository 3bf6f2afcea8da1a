# @package _global_
# RL on the raw (scaled, no X-11) reference folded into one mean cycle (reference.index defaults to
# cycle): the "rl" variant before time-indexed references existed.
variant: rl_folded
