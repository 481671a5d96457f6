# GenPlanner on Kubernetes: a stateless Deployment (models baked into the
# image), a Service, and a HorizontalPodAutoscaler on CPU.  Each replica runs
# one uvicorn process whose torch worker uses GENPLANNER_THREADS cores, so the
# CPU request equals that thread count; replicas scale out, batches scale up.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: genplanner
  labels: {app: genplanner}
spec:
  replicas: 2
  selector:
    matchLabels: {app: genplanner}
  template:
    metadata:
      labels: {app: genplanner}
    spec:
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: genplanner
          image: genplanner:latest
          imagePullPolicy: IfNotPresent
          ports:
            - {name: http, containerPort: 8000}
          env:
            - {name: PORT, value: "8000"}
            - {name: GENPLANNER_THREADS, value: "2"}
            - {name: GENPLANNER_MAX_BATCH_ROWS, value: "64"}
            - {name: GENPLANNER_MAX_WAIT_MS, value: "2"}
            - {name: GENPLANNER_MAX_QUEUE_ROWS, value: "512"}
            - {name: GENPLANNER_REQUEST_TIMEOUT_MS, value: "30000"}
          resources:
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          startupProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
---
apiVersion: v1
kind: Service
metadata:
  name: genplanner
  labels: {app: genplanner}
spec:
  selector: {app: genplanner}
  ports:
    - {name: http, port: 80, targetPort: http}
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: genplanner
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: genplanner}
  minReplicas: 2
  maxReplicas: 20
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
