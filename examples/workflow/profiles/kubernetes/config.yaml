# Snakemake 7.x profile: every job of examples/workflow/Snakefile as a Kubernetes pod
# (Snakemake's built-in executor, --kubernetes). Untested here (no cluster); see README.md.
#   snakemake -s examples/workflow/Snakefile --profile examples/workflow/profiles/kubernetes \
#     --config traversal=/data/walks/day1 shards=64 output=maps/city.h5 bin=/usr/bin \
#              mapbuild_args="--channels gist/color,ldb/color,bow/color"
# Snakemake 7 moves the declared inputs and outputs (vocabulary, shards, merged map) through
# the default remote provider, here an S3 bucket; relative paths (output) are then keys under
# default-remote-prefix. The pods run `container-image`, which must hold snakemake and the
# mpr tools (bin), and must see the traversals' images under the paths the manifests name
# (baked into the image or provided by the cluster): mapbuild reads them directly, Snakemake
# does not stage them. Credentials for S3 come from the environment (envvars).
kubernetes: mpr               # namespace
container-image: registry.example.org/mpr/mpr-tools:latest
default-remote-provider: S3
default-remote-prefix: YOUR_BUCKET/mpr-workflow
envvars:
  - AWS_ACCESS_KEY_ID
  - AWS_SECRET_ACCESS_KEY
jobs: 64
latency-wait: 60
restart-times: 1
keep-going: true
rerun-incomplete: true
printshellcmds: true
k8s-cpu-scalar: 0.95
default-resources:
  - mem_mb=2000
set-threads:
  - shard=4
  - vocabulary=4
set-resources:
  - merge:mem_mb=8000
