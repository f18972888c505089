# The web dashboard: a client of the coordinator's Service, itself a ClusterIP Service
# (reach it with `kubectl port-forward svc/tells-dashboard 8080`, or an Ingress of your
# own). It holds no token: each browser signs in with a client token.
apiVersion: v1
kind: Service
metadata:
  name: tells-dashboard
  labels:
    app.kubernetes.io/name: tells-dashboard
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: tells-dashboard
  ports:
    - name: http
      port: 8080
      targetPort: http
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tells-dashboard
  labels:
    app.kubernetes.io/name: tells-dashboard
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: tells-dashboard
  template:
    metadata:
      labels:
        app.kubernetes.io/name: tells-dashboard
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: dashboard
          image: tells
          args: ["tells", "--coordinator", "tells-coordinator:7070", "dashboard", "--listen", "0.0.0.0:8080"]
          ports:
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet:
              path: /
              port: http
            periodSeconds: 10
          resources:
            requests: {cpu: 50m, memory: 32Mi}
            limits: {memory: 128Mi}
