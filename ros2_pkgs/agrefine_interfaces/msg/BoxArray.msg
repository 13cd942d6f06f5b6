# N axis-aligned boxes over d states, as flat row-major arrays of shape (N, d):
# box i spans [lo[i*d + j], hi[i*d + j]] in state dims[j] (i < count, j < d), lo <= hi,
# in the units of the states (PlantLayout.state_units).

string[] dims      # (d,) the state names, in the problem's state order
uint32 count       # N, the number of boxes
float64[] lo       # (N*d,) lower bounds
float64[] hi       # (N*d,) upper bounds
