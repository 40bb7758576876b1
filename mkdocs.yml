site_name: jaxrl
site_description: JAX-accelerated, vectorized reinforcement learning in pure-functional jitted JAX
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - tables
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              # "chunk_size, devices: as in value_iteration" documents two
              # parameters on one line, which griffe reads as one unknown name
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: false
            separate_signature: true
            heading_level: 2
nav:
  - Home: index.md
  - Guides:
      - Exact dynamic programming: guides/exact-dp.md
      - Environments: guides/environments.md
      - Learners: guides/learners.md
      - After training: guides/after-training.md
      - Sweeps and run directories: guides/sweeps.md
      - Benchmarks: guides/benchmarks.md
      - Several hosts: multihost.md
  - Examples: examples.md
  - API reference:
      - Settings: reference/settings.md
      - jaxrl: api/jaxrl.md
      - jaxrl.planning: api/planning.md
      - jaxrl.sweeps: api/sweeps.md
      - jaxrl.sweeps.schedulers: api/schedulers.md
      - jaxrl.policy_io.export: api/export.md
      - jaxrl.policy_io.video: api/video.md
      - envs: api/envs.md
      - envs.gymnasium_env: api/gymnasium_env.md
