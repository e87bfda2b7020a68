# pre-commit install   (then ruff checks and formats each commit; CI runs the same ruff)
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7  # the same as the test extra's ruff pin in pyproject.toml
    hooks:
      - id: ruff-check
      - id: ruff-format
  - repo: local
    hooks:
      - id: pyright
        name: pyright (basic mode, the physics core; pinned in the test extra)
        entry: pyright -p .
        language: system
        types: [python]
        pass_filenames: false
