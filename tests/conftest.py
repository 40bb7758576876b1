import os

# Tests run on the CPU; keep XLA from grabbing every core's worth of threads per
# process beyond what this 2-core machine has.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
