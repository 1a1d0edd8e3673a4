# Ray cluster launcher config for AWS: a head that runs the sweep's driver, an autoscaling group of CPU workers
# (the candidates), and an optional GPU worker type. Bring it up from the repository root (see cluster/README.md):
#   ray get-auth-token --generate      # once: the cluster's token, ~/.ray/auth_token, copied to every node below
#   ray up cluster/aws.yaml
#   ray dashboard cluster/aws.yaml     # forwards the head's 127.0.0.1:8265 to this machine over SSH
#   RAY_ADDRESS=http://127.0.0.1:8265 make sweep CONFIG=paper OUT=s3://YOUR_BUCKET/coevo
cluster_name: coevo
max_workers: 4

provider:
  type: aws
  region: us-east-1
  cache_stopped_nodes: false     # terminate, not stop, idle workers: stopped disks still cost
  # The launcher's security group opens only SSH (22) to the world; Ray's ports stay inside the group.

auth:
  ssh_user: ubuntu

available_node_types:
  head:
    # The driver: CMA-ES, the results store and the shared controller's pretraining (sweep.pretrain_iterations),
    # which runs in the driver process. CPU 0: no candidate worker lands here.
    resources: {CPU: 0}
    node_config:
      InstanceType: c6i.2xlarge  # 8 vCPU, 16 GiB
      ImageId: ami-REPLACE-WITH-UBUNTU-24.04  # Ubuntu 24.04 (Python 3.12) in your region
      IamInstanceProfile:
        Name: coevo-results-writer  # an instance profile allowed to write the results bucket
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs: {VolumeSize: 100}
  cpu:
    # Candidates: sweep.worker_cpus CPUs each (paper: 2), so one node holds 16 workers.
    min_workers: 0
    max_workers: 4
    resources: {}
    node_config:
      InstanceType: c6i.8xlarge  # 32 vCPU, 64 GiB
      ImageId: ami-REPLACE-WITH-UBUNTU-24.04
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs: {VolumeSize: 100}
  gpu:
    # Optional: nothing in the shipped configs asks for a GPU, so the autoscaler never starts one unless a
    # sweep's workers request GPUs. (The setup below installs CPU torch; a GPU node needs the CUDA build.)
    min_workers: 0
    max_workers: 1
    resources: {}
    node_config:
      InstanceType: g5.2xlarge  # 8 vCPU, 1 A10G
      ImageId: ami-REPLACE-WITH-UBUNTU-24.04
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs: {VolumeSize: 150}

head_node_type: head

# The checkout (this repository) and the cluster's token go to every node.
file_mounts:
  ~/coevo: .
  ~/.ray/auth_token: ~/.ray/auth_token
rsync_exclude: [.venv, .git, results, "**/__pycache__"]

initialization_commands: []
# coevo installed exactly as the Makefile installs it (CPU torch first, then the pinned package), then checked.
setup_commands:
  - sudo apt-get update -q && sudo apt-get install -y -q python3-venv make
  - cd ~/coevo && make install
  - ~/coevo/.venv/bin/python -c "import ray, torch; assert ray.__version__ == '2.60.0' and torch.__version__.split('+')[0] == '2.13.0', (ray.__version__, torch.__version__)"
head_setup_commands: []
worker_setup_commands: []

# Token authentication on every node (RAY_AUTH_MODE=token, the token in ~/.ray/auth_token); the dashboard and job
# API on the head's 127.0.0.1 only, reached through `ray dashboard` (SSH port forwarding).
head_start_ray_commands:
  - ~/coevo/.venv/bin/ray stop
  - export PATH=$HOME/coevo/.venv/bin:$PATH RAY_AUTH_MODE=token && ulimit -n 65536 && ray start --head --port=6379 --dashboard-host=127.0.0.1 --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats
worker_start_ray_commands:
  - ~/coevo/.venv/bin/ray stop
  - export PATH=$HOME/coevo/.venv/bin:$PATH RAY_AUTH_MODE=token && ulimit -n 65536 && ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
