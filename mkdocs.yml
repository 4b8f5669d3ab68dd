site_name: evolve
site_description: Neuroevolution of neural-network policies for Gymnasium on a CPU
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Command line: usage.md
  - Configuration:
      - Guide: configuration.md
      - Reference: configuration-reference.md
  - Algorithms: algorithms.md
  - Python API: api.md
  - Runs on disk and resume: saved-runs.md
  - Evaluation and policies: evaluation.md
  - Deploying a policy: deploying.md
  - Performance: performance.md
  - Watching a run: monitoring.md
  - Plots and replays: plots.md
  - Comparing evolution and gradients: comparing.md
  - Determinism: determinism.md
  - Reliability: reliability.md
  - Ray cluster: ray.md
  - Results: results.md
  - Architecture for contributors: development.md
