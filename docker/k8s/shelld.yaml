# Sketch: shelld nodes sharing one Redis on Kubernetes (docs/DEPLOY.md). Apply with
#   kubectl apply -f docker/k8s/shelld.yaml
# after pushing the image of docker/Dockerfile as shelld:latest to a registry the cluster
# pulls from. Redis here is a single pod without persistence (working data only); use a
# managed or replicated Redis (not Redis Cluster: one job's keys are named inside scripts).
apiVersion: apps/v1
kind: Deployment
metadata: {name: shelld-redis}
spec:
  replicas: 1
  selector: {matchLabels: {app: shelld-redis}}
  template:
    metadata: {labels: {app: shelld-redis}}
    spec:
      containers:
        - name: redis
          image: redis:7-bookworm
          args: ["--save", "", "--appendonly", "no", "--maxmemory", "3gb",
                 "--maxmemory-policy", "noeviction"]
          ports: [{containerPort: 6379}]
          resources: {requests: {cpu: 250m, memory: 1Gi}, limits: {memory: 4Gi}}
---
apiVersion: v1
kind: Service
metadata: {name: shelld-redis}
spec:
  selector: {app: shelld-redis}
  ports: [{port: 6379, targetPort: 6379}]
---
apiVersion: apps/v1
kind: Deployment
metadata: {name: shelld}
spec:
  replicas: 3
  selector: {matchLabels: {app: shelld}}
  template:
    metadata: {labels: {app: shelld}}
    spec:
      # SIGTERM drains: running jobs get SHELLD_DRAIN_TIMEOUT, then go back to the queue
      terminationGracePeriodSeconds: 45
      containers:
        - name: shelld
          image: shelld:latest
          env:
            - {name: SHELLD_QUEUE_URL, value: "redis://shelld-redis:6379/0"}
            - {name: SHELLD_WORKERS, value: "2"}          # = the CPU limit below
            - {name: SHELLD_THREADS, value: "1"}
            - {name: SHELLD_QUEUE, value: "64"}
            - {name: SHELLD_CLAIM_TIMEOUT, value: "30"}
            - {name: SHELLD_MAX_RESULTS_BYTES, value: "2G"}
            - {name: SHELLD_DRAIN_TIMEOUT, value: "30"}
          ports: [{containerPort: 8080}]
          readinessProbe:       # 503 while draining or while Redis is unreachable
            httpGet: {path: /readyz, port: 8080}
            periodSeconds: 5
          livenessProbe:        # the process itself
            httpGet: {path: /healthz, port: 8080}
            periodSeconds: 15
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {cpu: "2", memory: 4Gi}
          securityContext: {readOnlyRootFilesystem: true, runAsNonRoot: true}
          volumeMounts: [{name: tmp, mountPath: /tmp}]
      volumes: [{name: tmp, emptyDir: {}}]
---
apiVersion: v1
kind: Service
metadata: {name: shelld}
spec:
  selector: {app: shelld}
  ports: [{port: 80, targetPort: 8080}]
