# The documentation site: `make docs` builds it into build/docs/ (warnings are errors).
site_name: relume
site_description: Capture light transport from a few hundred images and relight it (the kernel Nyström method).
docs_dir: docs
strict: true
exclude_docs: |
  /_hooks.py
hooks:
  - docs/_hooks.py
theme:
  name: mkdocs
  navigation_depth: 3
nav:
  - Home: index.md
  - Guides:
      - Capture a virtual scene: virtual-rig.md
      - Your own scene file: scene-files.md
      - A physical rig (capture sessions): capture-sessions.md
      - Adaptive acquisition: acquisition.md
      - Relight: relighting.md
      - View: viewer.md
      - Validate: evaluate.md
      - Import RTI and photometric-stereo captures: import.md
  - Reference:
      - Datasets and models on disk: datasets.md
      - The engine: engine.md
      - The paper's equations in the code: paper.md
      - Reliability: reliability.md
      - Architecture: architecture.md
      - Validation measurements: validation.md
      - Ideas measured and not kept: ideas.md
  - API:
      - relume: api/relume.md
      - relume.core: api/core.md
      - relume.io.datasets: api/io-datasets.md
      - relume.io.models: api/io-models.md
      - relume.lighting: api/lighting.md
      - relume.capture: api/capture.md
      - relume.scenes: api/scenes.md
      - relume.viewer: api/viewer.md
      - relume.evaluation: api/evaluation.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
