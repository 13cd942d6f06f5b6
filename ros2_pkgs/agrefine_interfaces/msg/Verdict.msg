# A verdict of the coordinator's plan monitor: one per checked plan step (final == ''), then the
# final verdict of the run (final != ''). Topic agrefine/coordinator/verdict: latched (reliable,
# transient local, depth 20: a late joiner gets the run's history), as the body of a
# SignedEnvelope signed by 'coordinator'. Typed form of the agrefine.verdict/1 document.

string FINAL_SATISFIED = "satisfied"      # x^k in sigma^k at every checked step
string FINAL_VIOLATED = "violated"        # x^k outside sigma^k at some step, or outside the guarantee
string FINAL_REFUSED = "refused"          # never actuated: a controller refused, missing, or an empty region
string FINAL_ABORTED = "aborted"          # a state older than one checked (simulator restarted from scratch)
string FINAL_STALLED = "stalled"          # no state before the liveness deadline
string FINAL_INTERRUPTED = "interrupted"  # stopped by SIGINT or SIGTERM

std_msgs/Header header     # a step check: stamp = t, the sample time of x^k (sim time); the final: publication
string final               # '' for a step check, else one of FINAL_*

# A step check (final == '').
uint32 step                # the plan step k
bool in_cell               # whether x^k is in sigma^k
float64 margin             # distance of x^k to the boundary of sigma^k, >= 0 inside, < 0 outside (units of the states)
string source              # where x^k came from: '' live, else the file of a restarted coordinator (trajectory.csv)

# The final verdict (final != '').
string problem_hash        # SHA-256 (hex) of the problem
string reason              # one line, for people
uint32[] steps_checked     # the plan steps checked
uint32[] unverified_steps  # the plan steps nobody observed
float64 worst_margin       # the smallest margin of the checked steps; NaN if none was checked
int32 resumed_from_step    # the first live step of a restarted coordinator; -1 if it was not restarted
