site_name: catmdp
site_description: The category of MDPs, computable (after "Reduce, Reuse, Recycle")
repo_url: ""
docs_dir: docs
theme:
  name: material
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Theorem 3: theorem3.md
  - Errata to the paper: paper_errata.md
  - Reduce, reuse, recycle: reduce_reuse_recycle.md
  - Exact mode: exact.md
  - Performance: performance.md
  - robosuite: robosuite.md
  - robosuite study: robosuite_study.md
  - robosuite study rounds:
      - Commands of every round: rounds/commands.md
      - Round 5: rounds/round_05.md
      - Round 6: rounds/round_06.md
      - Round 7: rounds/round_07.md
      - Round 8: rounds/round_08.md
      - Round 9: rounds/round_09.md
      - Round 10: rounds/round_10.md
      - Round 11: rounds/round_11.md
      - Round 12: rounds/round_12.md
      - Round 13: rounds/round_13.md
      - Round 14: rounds/round_14.md
      - Round 15: rounds/round_15.md
      - Round 16: rounds/round_16.md
      - Round 17: rounds/round_17.md
      - Round 18: rounds/round_18.md
      - Round 19: rounds/round_19.md
      - Round 20: rounds/round_20.md
      - Round 21: rounds/round_21.md
      - Round 22: rounds/round_22.md
      - Round 23: rounds/round_23.md
      - Round 24: rounds/round_24.md
      - Round 25: rounds/round_25.md
      - Round 26: rounds/round_26.md
      - Round 27: rounds/round_27.md
      - Round 28: rounds/round_28.md
      - Round 29: rounds/round_29.md
      - Round 30: rounds/round_30.md
      - Round 31: rounds/round_31.md
      - Round 32: rounds/round_32.md
      - Round 33: rounds/round_33.md
      - Round 34: rounds/round_34.md
      - Round 35: rounds/round_35.md
      - Round 36: rounds/round_36.md
      - Round 37: rounds/round_37.md
      - Round 38: rounds/round_38.md
      - Round 39: rounds/round_39.md
      - Round 40: rounds/round_40.md
      - Round 41: rounds/round_41.md
      - Round 42: rounds/round_42.md
      - Round 43: rounds/round_43.md
      - Round 44: rounds/round_44.md
      - Round 45: rounds/round_45.md
      - Round 46: rounds/round_46.md
      - Round 47: rounds/round_47.md
      - Round 48: rounds/round_48.md
      - Round 49: rounds/round_49.md
      - Round 50: rounds/round_50.md
      - Round 51: rounds/round_51.md
      - Round 52: rounds/round_52.md
      - Round 53: rounds/round_53.md
      - Round 54: rounds/round_54.md
      - Round 55: rounds/round_55.md
      - Round 56: rounds/round_56.md
      - Round 57: rounds/round_57.md
      - Round 58: rounds/round_58.md
      - Round 59: rounds/round_59.md
      - Round 60: rounds/round_60.md
      - 'Not done, through round 40': rounds/not_done_history.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            docstring_style: sphinx
            show_root_heading: true
            members_order: source
markdown_extensions:
  - tables
  - admonition
  - pymdownx.superfences
