# The documentation site: `pip install -e ".[docs]" && mkdocs build --strict` writes it to site/.
# Everything it shows is served from the site itself: no web fonts, no maths renderer and no
# script from another host (equations are plain text; see docs/css/extra.css). With plain .html
# URLs, site/index.html also works opened from disk (search needs a server: `mkdocs serve`, or
# `python -m http.server -d site`). The theme's offline plugin is not used: it loads a script
# from a CDN.
site_name: contirob-gym
site_description: >-
  A benchmark for continuum-robot shape identification: Chebyshev/SE(3) backbone model,
  Cosserat-rod ideal shapes, Gymnasium environments, baselines and leaderboards.
docs_dir: docs
site_dir: site
use_directory_urls: false

# helper code beside the pages, not pages
exclude_docs: |
  *.py
  __pycache__/

theme:
  name: material
  font: false # system fonts: no web-font download
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - navigation.footer
    - toc.follow
    - search.highlight
    - content.code.copy
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

extra:
  generator: false
extra_css:
  - css/extra.css

hooks:
  - docs/hooks.py

# Every link and anchor is checked: a broken one fails `mkdocs build --strict`. The leaderboard
# pages' links to their raw results (files of the repository, not of the site) are shown as
# repository paths by docs/hooks.py, so they are not links at all.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - def_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: false
  - pymdownx.inlinehilite
  - pymdownx.superfences
  # the env manuals write their formulas as $...$ / $$...$$: kept verbatim (no renderer)
  - pymdownx.arithmatex:
      generic: true
      tex_inline_wrap: ["", ""]
      tex_block_wrap: ["", ""]
  # the leaderboards are included from leaderboards/*.md, never copied
  - pymdownx.snippets:
      base_path:
        - !relative $config_dir
      check_paths: true

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            extensions:
              - griffe_sphinx
              - docs/griffe_rest.py:RestToMarkdown
            filters: public
            members_order: source
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_source: false
            show_bases: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            merge_init_into_class: true
            docstring_section_style: list
            heading_level: 2
            summary:
              attributes: false
              functions: true
              classes: true
              modules: false

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments:
      - environments/index.md
      - ContinuumFit-v0 and variants: environments/continuum-fit.md
      - ContinuumTrack-v0: environments/continuum-track.md
      - ContinuumTrack5-v0: environments/continuum-track5.md
  - Model and objectives: model.md
  - Physics and control: physics-control.md
  - Bring your own robot: byor.md
  - Dataset card: dataset.md
  - Benchmark:
      - Protocol: benchmark/protocol.md
      - Adding a method: benchmark/add-a-method.md
      - Running on a Ray cluster: benchmark/ray.md
  # one wrapper page per generated file: docs/leaderboards/<name>.md is the single line
  # --8<-- "leaderboards/<name>.md"; a new generated page needs its wrapper (the index links
  # to it, so the strict build fails until it exists)
  - Leaderboards:
      - leaderboards/README.md
      - paper: leaderboards/paper.md
      - paper-wide: leaderboards/paper-wide.md
      - s-shape: leaderboards/s-shape.md
      - s-shape-wide: leaderboards/s-shape-wide.md
      - noisy: leaderboards/noisy.md
      - noisy-wide: leaderboards/noisy-wide.md
      - synthetic: leaderboards/synthetic.md
      - synthetic-wide: leaderboards/synthetic-wide.md
      - loaded: leaderboards/loaded.md
      - loaded-s-shape: leaderboards/loaded-s-shape.md
      - helical: leaderboards/helical.md
      - helical-s-shape: leaderboards/helical-s-shape.md
      - sparse: leaderboards/sparse.md
      - fewer: leaderboards/fewer.md
      - ContinuumFit-v0 (protocol 1): leaderboards/ContinuumFit-v0.md
      - tracking (version 2): leaderboards/tracking-v2.md
      - tracking (version 1): leaderboards/tracking.md
      - soromox-tentacle representation: leaderboards/soromox-tentacle-representation.md
      - soromox-tentacle prediction: leaderboards/soromox-tentacle-prediction.md
  - Design contract: design.md
  - API reference:
      - api/index.md
      - contirob_gym: api/contirob_gym.md
      - kinematics: api/kinematics.md
      - kinematics.torch: api/kinematics-torch.md
      - metrics: api/metrics.md
      - identification: api/identification.md
      - measurements: api/measurements.md
      - uncertainty: api/uncertainty.md
      - priors: api/priors.md
      - physics: api/physics.md
      - control: api/control.md
      - datasets: api/datasets.md
      - envs: api/envs.md
      - tasks: api/tasks.md
      - scoring: api/scoring.md
      - benchmark: api/benchmark.md
      - tracking: api/tracking.md
      - leaderboard: api/leaderboard.md
      - protocols.protocol3: api/protocol3.md
  - Changelog: changelog.md
