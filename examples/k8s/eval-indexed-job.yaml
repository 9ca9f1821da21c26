# A libero-integral evaluation as a Kubernetes Indexed Job: 8 pods, each running one shard.
# Kubernetes sets JOB_COMPLETION_INDEX (0..7) in each pod; `eval --shard auto --shards 8` turns
# it into shard index+1 of 8. Keep --shards equal to `completions`.
#
#   kubectl apply -f examples/k8s/eval-indexed-job.yaml
#   kubectl wait --for=jsonpath='{.status.active}'=0 --timeout=24h job/libero-eval
#   kubectl apply -f examples/k8s/merge-job.yaml
#
# The merge runs whether or not every shard succeeded, and lists what failed shards left missing.
# All pods share a ReadWriteMany volume (`libero-runs`) holding the run directories and, so that
# LIBERO's data is downloaded once, the cache. A failed pod is retried (backoffLimitPerIndex) and
# resumes its shard (--resume). The policy server: a sidecar per pod (uncomment it), or a
# Service address in POLICY.
apiVersion: batch/v1
kind: Job
metadata:
  name: libero-eval
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: eval
          image: ghcr.io/YOUR_ORG/libero-integral:latest   # an image with the built binary
          env:
            - name: LIBERO_INTEGRAL_CACHE
              value: /runs/cache
            - name: POLICY
              value: openpi:ws://127.0.0.1:8000
          command: ["libero-integral"]
          args:
            - eval
            - --suite
            - libero
            - --seeds
            - "0,1,2"
            - --episodes
            - "50"
            - --policy
            - $(POLICY)
            - --shard
            - auto
            - --shards
            - "8"
            - --resume
            - --out
            - /runs/pi05-libero/shard-$(JOB_COMPLETION_INDEX)
          resources:
            requests:
              cpu: "8"
              memory: 16Gi
          volumeMounts:
            - name: runs
              mountPath: /runs
        # - name: policy-server
        #   image: YOUR_OPENPI_SERVER_IMAGE
        #   args: ["uv", "run", "scripts/serve_policy.py", "--env", "LIBERO"]
        #   resources: { limits: { nvidia.com/gpu: 1 } }
      volumes:
        - name: runs
          persistentVolumeClaim:
            claimName: libero-runs
