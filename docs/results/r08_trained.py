"""An invariant model trained and tested at R = 0.8 with the reset's degree check and D tied to it
(docs/results.md, "Generalisation"): PYTHONPATH=build/python python3 r08_trained.py L W SEED
prints the model's and the nominal's test numbers as JSON (r08-trained-2026-12-25.json)."""
import sys, json, cvgnn
layers, width, seed = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
env = cvgnn.SwarmConfig(comm_radius=0.8, interaction_distance=0.8, reset_degree_radius=0.8)
config = cvgnn.DaggerConfig(layers=layers, width=width, seed=seed)
config.env = env
cvgnn.set_num_threads(1)
trainer = cvgnn.DaggerTrainer(config)
trainer.train()
path = f"/tmp/r08/inv_L{layers}_W{width}_s{seed}.json"
trainer.save_model(path)
test = cvgnn.evaluate(path, env=env, episodes=50, threads=1)
nom = cvgnn.evaluate("nominal", env=env, episodes=50, threads=1)
import numpy as np
print(json.dumps({"model": path, "final_variance_mean": test["final_variance_mean"],
                  "median": float(np.median(test["final_variances"])),
                  "cost_mean": test["cost_mean"], "nominal_fv": nom["final_variance_mean"],
                  "nominal_median": float(np.median(nom["final_variances"])),
                  "nominal_cost": nom["cost_mean"], "floor": test.get("component_floor_mean"),
                  "final_floor": test.get("component_floor_final_mean")}))
