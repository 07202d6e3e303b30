site_name: quadjax
site_description: A JAX-native, differentiable, batched multicopter simulator for learning
repo_url: ""
docs_dir: docs
site_dir: build/site
strict: true
nav:
  - Home: index.md
  - Installing: installing.md
  - Configuration: configuration.md
  - Model and conventions: model.md
  - Environments: environments.md
  - Training: training.md
  - Swarms: swarms.md
  - System identification: sysid.md
  - Optimal control: control.md
  - Benchmarks: benchmarks.md
  - Reliability: reliability.md
  - API reference: api.md
  - Changelog: changelog.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
