# The GPU validation run: train, evaluate and benchmark in one device call, results under $OUT.
#
#   bash experiments/device_run.sh PART...      (on the device; carry .whl .gl .pgbase)
#
# PART (run in the order given; each one is cut at its own time limit so one stuck part cannot
# take the call's 600 s):
#   horse, dog        python -m vian_jax.train gait=<g>                   (~3.5 min each on an H100)
#   rl_horse, rl_dog  the same with variant=rl (paper table's RL rows)
#   backflip          python -m vian_jax.train task=backflip               (~3.5 min)
#   horse_5ms         gait=horse with env.sim_dt=0.005 (4 physics steps per control step)
#   playground_ppo    Playground's Go1 Brax PPO, 20 M steps (the throughput anchor, ~5 min)
#   bench_env         experiments/bench_env.py at 8192 and 16384 envs, every row (~2.5 min; bench_* parts always run first)
#   bench_env_5ms     the same with --env sim_dt=0.005 (4 physics steps per control step)
#   bench_x11         experiments/bench_x11.py --no-x13 (~1 min)
# Every training part writes $OUT/<part>.log and $OUT/run_<part>.tgz (run folder without checkpoints);
# $OUT/walls.txt has each part's exit status and wall time. A device call lasts at most 600 s:
# at most 2 training parts per call, e.g. `horse backflip bench_env`, then `rl_horse rl_dog`.
set -o pipefail
cd "$(dirname "$0")/.." || exit 1
source experiments/device_env.sh || exit 1
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"

timed() {  # timed NAME LIMIT_S COMMAND...: runs COMMAND with a time limit, logs to $OUT/NAME.log
    local name=$1 limit=$2 t0 rc
    shift 2
    t0=$(date +%s)
    timeout "$limit" "$@" >"$OUT/$name.log" 2>&1
    rc=$?
    echo "$name rc=$rc wall_s=$(($(date +%s) - t0))" | tee -a "$OUT/walls.txt"
    tail -n 15 "$OUT/$name.log"
}

train_part() {  # train_part NAME OVERRIDES...
    local name=$1
    shift
    timed "$name" 300 python3 -m vian_jax.train "$@" run_dir="/tmp/runs/$name"
    tar -C /tmp/runs -czf "$OUT/run_$name.tgz" --exclude=checkpoints "$name"
}

bench_env_part() {  # bench_env_part NAME BENCH_ARGS...: experiments/bench_env.py at 8192 and 16384 envs
    local name=$1
    shift
    python3 .pgbase/prep_pg.py >/dev/null 2>&1  # Playground's Go1 XML without the visual meshes
    timed "$name" 240 python3 experiments/bench_env.py --batches 8192 16384 --steps 50 --repeats 3 "$@" \
        --out "$OUT/$name.json"
}

# bench_* parts go first, in the order given: they are short, and as the last part bench_env was
# cut by the call's limit (session 3)
bench=() rest=()
for part in "$@"; do if [[ $part == bench_* ]]; then bench+=("$part"); else rest+=("$part"); fi; done
for part in "${bench[@]}" "${rest[@]}"; do
    case $part in
        horse | dog) train_part "$part" gait="$part" ;;
        rl_horse | rl_dog) train_part "$part" gait="${part#rl_}" variant=rl ;;
        backflip) train_part backflip task=backflip ;;
        horse_5ms) train_part horse_5ms gait=horse env.sim_dt=0.005 ;;
        playground_ppo)
            python3 .pgbase/prep_pg.py >/dev/null 2>&1
            PYTHONPATH=$PYTHONPATH:$PWD/.pgbase IMPL=jax timed playground_ppo 420 \
                python3 .pgbase/pg_go1.py Go1JoystickFlatTerrain 20000000 ;;
        bench_env) bench_env_part bench_env ;;
        bench_env_5ms) bench_env_part bench_env_5ms --rows gait gait_dr raw playground --env sim_dt=0.005 ;;
        bench_x11) timed bench_x11 150 python3 experiments/bench_x11.py --no-x13 --out "$OUT/bench_x11_gpu.json" ;;
        *) echo "device_run.sh: unknown part '$part' (see the header)" >&2; exit 2 ;;
    esac
done
ls -la "$OUT"
