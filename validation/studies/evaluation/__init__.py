"""`softarm evaluate`: every controller on every plant. `registry` names the controllers; `policies` loads trained
ones; `static` is the paper's Table 1 on the reduced and the FE model (run, model-based rollouts, figures); `in_time`
is the evaluation on the FE arm in time (controllers, episodes, run, results, figures). Imported by module path: this
package re-exports nothing."""

__all__: list[str] = []
