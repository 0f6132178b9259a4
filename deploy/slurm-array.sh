#!/usr/bin/env bash
# lienm workers as a Slurm job array (deploy/README.md): each array task runs one
# `lienm worker --exit-when-idle` against the shared PostgreSQL database and ends when nothing
# is left to claim. Queue the work first (`lienm campaign FILE --db "$LIENM_DB"`), then:
#
#   LIENM_DB=postgres://lienm:SECRET@db.cluster/lienm sbatch --export=ALL deploy/slurm-array.sh
#
# A task that is cancelled or preempted gets SIGTERM first (--signal below): its job becomes
# interrupted at its next time step and another task resumes it from its last stored point. A
# task killed outright loses at most the point in progress; its job is taken back once its
# lease (--lease-s) runs out.
#SBATCH --job-name=lienm-workers
#SBATCH --array=0-15%8
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=04:00:00
#SBATCH --signal=B:TERM@120
#SBATCH --output=lienm-worker-%A_%a.log
set -euo pipefail
: "${LIENM_DB:?export LIENM_DB=postgres://USER:PASSWORD@HOST/DB (sbatch --export=ALL)}"
LIENM=${LIENM:-lienm}
# exec: the worker itself receives Slurm's SIGTERM
exec "$LIENM" worker --db "$LIENM_DB" --concurrency 1 --job-threads "${SLURM_CPUS_PER_TASK:-1}" --lease-s 60 --exit-when-idle
