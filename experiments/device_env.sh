# Prepares a GPU host for experiments/device_run.sh; source it once per shell from the repository root:
#   source experiments/device_env.sh
# (e.g. `source experiments/device_env.sh && PAR=2 bash experiments/device_run.sh A B && bash
# experiments/device_run.sh C` runs A and B side by side, then C alone, with one set-up).
#
# It installs what is missing: JAX's CUDA build (`pip install -U "jax[cuda13]"`; set JAX_CUDA=cuda12
# for a CUDA 12 driver) and this package with its dependencies (`pip install -e ".[deploy]"`, MuJoCo,
# MJX, Brax, Hydra, tensorboardX, ...). A host without network access installs from a folder of
# wheels instead: WHEELS=/path/to/wheels (pip's --no-index --find-links). Videos need an EGL driver
# (MUJOCO_GL=egl; the NVIDIA driver provides one). It then prints the card, driver and versions.
set -o pipefail
pip_from=()
[ -n "${WHEELS:-}" ] && pip_from=(--no-index --find-links "$WHEELS")
python3 -c "import jax; assert jax.default_backend() == 'gpu'" 2>/dev/null \
    || python3 -m pip install -q "${pip_from[@]}" -U "jax[${JAX_CUDA:-cuda13}]" || return 1
python3 -c "import vian_jax, mujoco.mjx, brax, hydra" 2>/dev/null \
    || python3 -m pip install -q "${pip_from[@]}" -e ".[deploy]" || return 1
export PYTHONUNBUFFERED=1 MUJOCO_GL=${MUJOCO_GL:-egl}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
python3 -c "import jax, mujoco, brax; from mujoco import mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__, 'brax', brax.__version__)"
export VIAN_DEVICE_ENV=1  # experiments/device_run.sh then skips this set-up (a second run in the same shell)
