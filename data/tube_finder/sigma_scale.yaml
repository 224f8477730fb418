sources:
  learned:
    k_by_views: [5.53, 6.887, 5.485, 5.387]
    tops_by_views: [297, 292, 300, 300]
  geometric:
    k_by_views: [3.74, 6.657, 7.026, 6.093]
    tops_by_views: [297, 292, 300, 300]
  oracle:
    k_by_views: [4.362, 1.839, 1.57, 1.44]
    tops_by_views: [297, 292, 300, 300]
fitted_on: {folder: ../renders/multiview-tune, scenes: 20}
command: bench/tube_finder.py --views 4 --scenes ../renders/multiview-tune --count 20 --fit-sigma
created: '2026-12-21T22:04:16Z'
