#!/usr/bin/env bash
# Builds satdata-trainer-cuda (candle's CUDA backend) on any Linux x86_64 machine, GPU or not.
#
# With `nvcc` on PATH (or NVCC / CUDA_HOME set) it uses that toolkit. Otherwise it installs one from
# NVIDIA's wheels on PyPI into a virtual environment (trainer/cuda/.toolkit, or $CUDA_TOOLKIT_DIR):
# nvcc, NVVM, the CUDA headers and CCCL, and the libraries candle links (cudart, nvrtc, cuBLAS, cuRAND).
# The wheels do not ship the driver's link stub `libcuda.so`, so the script writes one: every driver API
# function that cuda.h declares, each returning CUDA_ERROR_NO_DEVICE, under the soname libcuda.so.1. The
# binary links against it and loads the real driver's libcuda.so.1 at run time; with the stub on
# LD_LIBRARY_PATH (`build.sh --smoke` does this) it starts on a machine without a GPU and reports that no
# CUDA device is present.
#
#   trainer/cuda/build.sh                  # release build: trainer/cuda/target/release/satdata-trainer-cuda
#   trainer/cuda/build.sh --smoke          # also start it here against the stub driver (needs no GPU)
#   trainer/cuda/build.sh --profile dev    # another cargo profile (the test command builds `dev`)
#
# At run time the binary needs the CUDA libraries it links (cudart, nvrtc, cuBLAS, cuRAND) on the loader's
# path, besides the driver: a system toolkit's, or the wheels' (build.sh prints their directory).
#
# CUDA_COMPUTE_CAP picks the GPU architecture the kernels are compiled for (default 90, an H100; 80 is an
# A100, 89 an L4 / RTX 40xx); on a machine with a GPU, nvidia-smi's answer is used when it is unset.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
smoke=0
profile=release
while [[ $# -gt 0 ]]; do
    case "$1" in
        --smoke) smoke=1 ;;
        --profile) profile=${2:?--profile needs a name}; shift ;;
        *) echo "usage: trainer/cuda/build.sh [--smoke] [--profile NAME]" >&2; exit 2 ;;
    esac
    shift
done

# One CUDA release for every part (cudarc 0.19, candle 0.11's, knows CUDA up to 13.4).
cuda_version=13.2.86
wheels=(
    "nvidia-cuda-nvcc==$cuda_version" "nvidia-nvvm==$cuda_version" "nvidia-cuda-crt==$cuda_version"
    "nvidia-cuda-runtime==$cuda_version" "nvidia-cuda-nvrtc==$cuda_version" "nvidia-cuda-cccl==$cuda_version"
    "nvidia-cublas==13.3.0.5" "nvidia-curand==10.4.2.66"
)

if [[ -z "${NVCC:-}" && -z "${CUDA_HOME:-}" ]] && ! command -v nvcc > /dev/null; then
    toolkit_env=${CUDA_TOOLKIT_DIR:-$here/.toolkit}
    if [[ ! -x "$toolkit_env/bin/python" ]]; then
        python3 -m venv "$toolkit_env"
    fi
    echo "build.sh: installing CUDA $cuda_version from NVIDIA's wheels into $toolkit_env" >&2
    "$toolkit_env/bin/python" -m pip install --quiet --disable-pip-version-check "${wheels[@]}"
    root=$("$toolkit_env/bin/python" -c 'import nvidia, os; print(os.path.join(list(nvidia.__path__)[0], "cu13"))')

    # The linker wants the unversioned names; the wheels ship only the sonames.
    for lib in "$root"/lib/lib*.so.*; do
        name=$(basename "$lib")
        ln -sf "$name" "$root/lib/${name%%.so.*}.so"
    done

    # The driver's link stub, from the toolkit's own cuda.h (macros expanded, so the _v2 names are the ones
    # bound).
    mkdir -p "$root/lib/stubs"
    stub_c="$root/lib/stubs/libcuda_stub.c"
    {
        echo "/* Link stub for the CUDA driver (written by trainer/cuda/build.sh): never the driver itself. */"
        cc -E -P -I"$root/include" -x c "$root/include/cuda.h" \
            | tr '\n' ' ' | tr ';' '\n' \
            | grep -oE '^ *(extern +)?CUresult +cu[A-Za-z0-9_]+ *\(' \
            | grep -oE 'cu[A-Za-z0-9_]+ *\($' | tr -d ' (' | sort -u \
            | sed 's/.*/int &(void) { return 100; }/'
    } > "$stub_c"
    cc -shared -fPIC -Wl,-soname,libcuda.so.1 -o "$root/lib/stubs/libcuda.so" "$stub_c"
    ln -sf libcuda.so "$root/lib/stubs/libcuda.so.1"

    export CUDA_HOME=$root
    export NVCC=$root/bin/nvcc
    export PATH=$root/bin:$PATH
    export LIBRARY_PATH=$root/lib:$root/lib/stubs${LIBRARY_PATH:+:$LIBRARY_PATH}
    runtime_libs=$root/lib
    stub_libs=$root/lib/stubs
else
    runtime_libs=${CUDA_HOME:+$CUDA_HOME/lib64}
    stub_libs=${CUDA_HOME:+$CUDA_HOME/lib64/stubs}
fi

if [[ -z "${CUDA_COMPUTE_CAP:-}" ]] && ! command -v nvidia-smi > /dev/null; then
    export CUDA_COMPUTE_CAP=90
fi

# Start from the main workspace's lock file, so the two builds resolve the same versions.
if [[ ! -f "$here/Cargo.lock" ]]; then
    cp "$here/../../Cargo.lock" "$here/Cargo.lock"
fi
cargo build --profile "$profile" --manifest-path "$here/Cargo.toml"

target_dir=${CARGO_TARGET_DIR:-$here/target}
profile_dir=$profile
[[ $profile == dev ]] && profile_dir=debug
binary=$target_dir/$profile_dir/satdata-trainer-cuda
echo "build.sh: built $binary" >&2
if [[ -n "$runtime_libs" ]]; then
    echo "build.sh: run it with LD_LIBRARY_PATH=$runtime_libs (the CUDA libraries it links)" >&2
fi

if [[ $smoke == 1 ]]; then
    # Start it against the stub driver: the CLI runs, and opening the device fails with CUDA's own error.
    export LD_LIBRARY_PATH=${runtime_libs}:${stub_libs}${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
    export RUST_BACKTRACE=0 RUST_LIB_BACKTRACE=0
    "$binary" --help > /dev/null
    if output=$("$binary" eval "$here" --data "$here" 2>&1); then
        echo "build.sh: smoke: expected the stub driver to report no CUDA device, but it ran:" >&2
        echo "$output" >&2
        exit 1
    fi
    if ! echo "$output" | grep -q "opening the CUDA device" || ! echo "$output" | grep -q "CUDA_ERROR_NO_DEVICE"; then
        echo "build.sh: smoke: unexpected error: $output" >&2
        exit 1
    fi
    echo "build.sh: smoke: the binary starts and reports: $(echo "$output" | tr '\n' ' ')" >&2
fi
