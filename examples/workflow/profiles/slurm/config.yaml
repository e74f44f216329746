# Snakemake 7.x profile: every job of examples/workflow/Snakefile as a SLURM batch job
# (Snakemake's built-in SLURM executor, --slurm, Snakemake >= 7.19).
#   snakemake -s examples/workflow/Snakefile --profile examples/workflow/profiles/slurm \
#     --config traversal=/shared/walks/day1 shards=64 output=/shared/maps/city.h5 \
#              bin=/shared/mpr/bin mapbuild_args="--channels gist/color,ldb/color,bow/color"
# The tools, the traversals and OUTPUT must be on a file system every node sees (the
# executor assumes a shared file system). Replace the account and partition with your
# cluster's; mem_mb/runtime are per job (one shard of ~10k frames at 320x240 needs well under
# 2 GB; the merge streams, see docs/scale.md).
slurm: true
jobs: 64                  # shard jobs in the queue at once
latency-wait: 60          # shared file systems may show a new file late
restart-times: 1          # a job that fails (node lost, preempted) is retried once
keep-going: true          # the other shards go on when one fails; rerun to finish it
rerun-incomplete: true
printshellcmds: true
default-resources:
  - slurm_account=YOUR_ACCOUNT
  - slurm_partition=YOUR_PARTITION
  - mem_mb=2000
  - runtime=120           # minutes
set-threads:
  - shard=4
  - vocabulary=4
set-resources:
  - merge:mem_mb=8000
  - merge:runtime=240
