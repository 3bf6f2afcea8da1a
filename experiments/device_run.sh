# Training runs and benchmarks on a GPU host in one go, results under $OUT (default /tmp/out).
#
#   OUT=results bash experiments/device_run.sh PART...
#
# Run from a clone on any host with an NVIDIA GPU; experiments/device_env.sh (sourced first unless
# the shell has done so) installs JAX's CUDA build and the package where they are missing.
#
# PART (run in the order given; each one is cut at its own time limit, PART_LIMIT, so that one stuck
# part cannot hold up the others):
#   horse, dog        python -m vian_jax.train gait=<g>: Table I with its terrain steps, the gaits' default
#                     (~3.3 min each on an H100 on flat ground, before the steps default; add _flat for that)
#   <kind>_<clip>     Table II's learned rows (docs/paper_table.md): kind vian (= the bare clip name),
#                     vian_time (reference.index=time), rl or rl_time (variant=rl: the raw trajectories
#                     in time, the paper's baseline), rl_folded (variant=rl_folded: the raw reference
#                     folded into one cycle, what rl_<clip> trained before reference.index existed);
#                     clip horse, dog, or the real-motion clips pace, trotreal, canter (real_clips/dog_pace.csv,
#                     real_clips/dog_trot_real.csv, real_clips/dog_canter.csv from
#                     experiments/mocap_clips.py --out real_clips, in the clone's real_clips/)
#   backflip          python -m vian_jax.train task=backflip               (~3.3 min)
#   <part>_5ms        any training part with env.sim_dt=0.005 (the default since commit 8e3d1b0)
#   <part>_4ms        any training part with env.sim_dt=0.004 (5 physics steps per control step, the default before 8e3d1b0)
#   <part>_2p5ms      any training part with env.sim_dt=0.0025 (8 physics steps per control step; the backflip
#                     transfers to the C engine at 2.5 ms or less, docs/deploy.md)
#   <part>_lr3e-4     any training part with ppo.learning_rate=3e-4 (suffixes combine: dog_5ms_lr3e-4)
#   <part>_const      any training part with ppo.learning_rate_schedule=constant (Adam at ppo.learning_rate throughout)
#   <part>_nosel      any training part with select.every=0 (no evaluation during training: the last policy is kept)
#   <part>_steps      any training part with Table I's terrain steps (env.scene=steps env.randomization.terrain_steps=null,
#                     the row on because the scene has steps): the gaits' default now, so horse_steps trains what horse
#                     does; the name is kept for the parts run under it when flat ground was the default (they passed
#                     terrain_steps=true). Evaluate a returned run folder in the C engine on the CPU with
#                     python -m vian_jax.evaluate RUN_DIR engine=mujoco (docs/deploy.md)
#   <part>_flat       any training part on flat ground (env.scene=flat; the terrain steps row follows the scene and
#                     is off), e.g. horse_flat, dog_flat: the default before the terrain steps
#   <part>_s<N>       any training part with seed=N (N = 0..9)
#   <part>_<N>m       any training part with ppo.num_timesteps=N million (e.g. horse_30m)
#   <part>_mb<K>      any training part with ppo.num_minibatches=K and ppo.batch_size=8192/K (the same
#                     8192 rollouts per update in K minibatches; default K = 32)
#   <part>_upb<K>     any training part with ppo.num_updates_per_batch=K (default 4)
#   <part>_cold       any training part with an empty compilation cache of its own (a cold start even
#                     when an earlier part of the call compiled the same programs)
#   <part>_nocache    any training part with compilation_cache=null (JAX's persistent cache off)
#   playground_ppo    MuJoCo Playground's Go1 Brax PPO, PG_STEPS steps (default 20 M; the throughput anchor, ~5 min),
#                     with the baseline scripts in PLAYGROUND_DIR (default .pgbase: pg_go1.py, which trains
#                     Playground's Go1JoystickFlatTerrain with its Brax PPO settings, and prep_pg.py, which strips
#                     the Go1 XML's visual meshes; they need `pip install playground`)
#   bench_env         experiments/bench_env.py at 8192 and 16384 envs, every row (~2.5 min; bench_* parts always run first)
#   bench_env_5ms     the same with --env sim_dt=0.005 (the default since commit 8e3d1b0), rows gait gait_dr raw playground
#   bench_env_4ms     the same with --env sim_dt=0.004 (5 physics steps per control step)
#   bench_env_small   bench_env's gait, gait_dr, raw and playground rows at 1024 and 4096 envs
#   bench_env_steps   bench_env's gait, gait_dr and raw rows in the steps scene (--env scene=steps; bench_env's rows
#                     are on flat ground otherwise), its steps randomized in gait_dr: what the gaits train on
#   bench_x11         experiments/bench_x11.py --no-x13 (~1 min)
# Every training part writes $OUT/<part>.log and $OUT/run_<part>.tgz (run folder without checkpoints);
# $OUT/walls.txt has each part's exit status and wall time.
# GPUS=N (a host of N GPUs): training parts run N at a time, one per GPU (CUDA_VISIBLE_DEVICES).
# PAR=N (one GPU): training parts run N at a time on the one GPU, each with 0.9/N of its memory
# (one part compiles while another trains); for results, not for timings (they share the card).
# PART_LIMIT=S cuts each training part at S seconds (default 300); TRAIN_EXTRA="k=v ..." adds overrides to
# every training part (e.g. video=false).
# Each run folder's timings.json says where its time went (vian_jax.learn.timing); $OUT/timings.txt
# collects their one-line summaries.
set -o pipefail
cd "$(dirname "$0")/.." || exit 1
[ -n "${VIAN_DEVICE_ENV:-}" ] || source experiments/device_env.sh || exit 1  # set up once per shell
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
    # shellcheck disable=SC2086  # TRAIN_EXTRA: overrides added to every training part, e.g. TRAIN_EXTRA=video=false
    timed "$name" "${PART_LIMIT:-300}" python3 -m vian_jax.train "$@" ${TRAIN_EXTRA:-} run_dir="/tmp/runs/$name"
    tar -C /tmp/runs -czf "$OUT/run_$name.tgz" --exclude=checkpoints "$name"
    grep -h "where the time went" "$OUT/$name.log" | sed "s/^/$name: /" >>"$OUT/timings.txt"
}

bench_env_part() {  # bench_env_part NAME BENCH_ARGS...: experiments/bench_env.py (--batches 8192 16384 unless given)
    local name=$1
    shift
    python3 "${PLAYGROUND_DIR:-.pgbase}/prep_pg.py" >/dev/null 2>&1  # Playground's Go1 XML without the visual meshes
    timed "$name" 240 python3 experiments/bench_env.py --batches 8192 16384 --steps 50 --repeats 3 "$@" \
        --out "$OUT/$name.json"
}

train_overrides() {  # train_overrides PART: the python -m vian_jax.train overrides of a training part
    local part=$1 extra=()
    while true; do
        case $part in
            *_5ms) extra+=(env.sim_dt=0.005); part=${part%_5ms} ;;
            *_4ms) extra+=(env.sim_dt=0.004); part=${part%_4ms} ;;
            *_2p5ms) extra+=(env.sim_dt=0.0025); part=${part%_2p5ms} ;;
            *_lr3e-4) extra+=(ppo.learning_rate=3e-4); part=${part%_lr3e-4} ;;
            *_const) extra+=(ppo.learning_rate_schedule=constant); part=${part%_const} ;;
            *_nosel) extra+=(select.every=0); part=${part%_nosel} ;;
            *_steps) extra+=(env.scene=steps env.randomization.terrain_steps=null); part=${part%_steps} ;;
            *_flat) extra+=(env.scene=flat); part=${part%_flat} ;;
            *_s[0-9]) extra+=(seed="${part##*_s}"); part=${part%_s[0-9]} ;;
            *_[0-9]m | *_[0-9][0-9]m | *_[0-9][0-9][0-9]m)
                local m=${part##*_}; m=${m%m}; extra+=(ppo.num_timesteps="${m}000000"); part=${part%_*} ;;
            *_mb[0-9] | *_mb[0-9][0-9] | *_mb[0-9][0-9][0-9])
                local k=${part##*_mb}; extra+=(ppo.num_minibatches="$k" ppo.batch_size=$((8192 / k))); part=${part%_mb*} ;;
            *_upb[0-9]) extra+=(ppo.num_updates_per_batch="${part##*_upb}"); part=${part%_upb[0-9]} ;;
            *_cold) extra+=(compilation_cache="/tmp/jax_cache_cold_$$_${RANDOM}"); part=${part%_cold} ;;
            *_nocache) extra+=(compilation_cache=null); part=${part%_nocache} ;;
            *) break ;;
        esac
    done
    [ "$part" = backflip ] && { echo task=backflip "${extra[@]}"; return 0; }
    local clip=${part##*_} kind=${part%_*} src
    [ "$kind" = "$part" ] && kind=vian
    case $clip in
        horse | dog) src=(gait="$clip") ;;
        pace) src=(clip=real_clips/dog_pace.csv mapping=vian) ;;
        trotreal) src=(clip=real_clips/dog_trot_real.csv mapping=vian) ;;
        canter) src=(clip=real_clips/dog_canter.csv mapping=vian) ;;
        *) return 1 ;;
    esac
    case $kind in
        vian) ;;
        vian_time) extra+=(reference.index=time) ;;
        rl | rl_time) extra+=(variant=rl) ;;
        rl_folded) extra+=(variant=rl_folded) ;;
        *) return 1 ;;
    esac
    echo "${src[@]}" "${extra[@]}"
}

# bench_* parts go first, in the order given: they are short
bench=() rest=() n_train=0
for part in "$@"; do
    case $part in
        bench_env | bench_env_5ms | bench_env_4ms | bench_env_small | bench_env_steps | bench_x11) bench+=("$part") ;;
        playground_ppo) rest+=("$part") ;;
        *) train_overrides "$part" >/dev/null || { echo "device_run.sh: unknown part '$part' (see the header)" >&2; exit 2; }
           rest+=("$part") ;;
    esac
done
for part in "${bench[@]}" "${rest[@]}"; do
    case $part in
        playground_ppo)
            python3 "${PLAYGROUND_DIR:-.pgbase}/prep_pg.py" >/dev/null 2>&1
            PYTHONPATH=${PYTHONPATH:-}:${PLAYGROUND_DIR:-$PWD/.pgbase} IMPL=jax timed playground_ppo 420 \
                python3 "${PLAYGROUND_DIR:-.pgbase}/pg_go1.py" Go1JoystickFlatTerrain "${PG_STEPS:-20000000}" ;;
        bench_env) bench_env_part bench_env ;;
        bench_env_5ms) bench_env_part bench_env_5ms --rows gait gait_dr raw playground --env sim_dt=0.005 ;;
        bench_env_4ms) bench_env_part bench_env_4ms --rows gait gait_dr raw playground --env sim_dt=0.004 ;;
        bench_env_small) bench_env_part bench_env_small --rows gait gait_dr raw playground --batches 1024 4096 ;;
        bench_env_steps) bench_env_part bench_env_steps --rows gait gait_dr raw --env scene=steps ;;
        bench_x11) timed bench_x11 150 python3 experiments/bench_x11.py --no-x13 --out "$OUT/bench_x11_gpu.json" ;;
        *) read -ra ovr <<<"$(train_overrides "$part")"
           if [ "${GPUS:-1}" -gt 1 ]; then  # one part per GPU, GPUS at a time
               (export CUDA_VISIBLE_DEVICES=$((n_train % GPUS)); train_part "$part" "${ovr[@]}") &
               n_train=$((n_train + 1)); [ $((n_train % GPUS)) -eq 0 ] && wait
           elif [ "${PAR:-1}" -gt 1 ]; then  # PAR parts at once on the one GPU
               (export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / ${PAR}, 3))")
                train_part "$part" "${ovr[@]}") &
               n_train=$((n_train + 1)); [ $((n_train % PAR)) -eq 0 ] && wait
           else
               train_part "$part" "${ovr[@]}"
           fi ;;
    esac
done
wait
ls -la "$OUT"
