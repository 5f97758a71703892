#!/usr/bin/env python3
"""ATE of a LIO trajectory against the truth: `python3 bench/lio_ate.py LIO.tum TRUTH.tum`.

Poses matched by stamp (to 1 ms), positions aligned by the rigid transform of least squares
(Horn 1987, unit quaternion as the top eigenvector, by power iteration: no numpy), RMSE printed
in mm and in % of the truth path length."""
import sys, math
lio_path, truth_path = sys.argv[1], sys.argv[2]
def tum(p):
    r=[]
    for l in open(p):
        if l.startswith('#') or not l.strip(): continue
        v=[float(x) for x in l.split()]; r.append((v[0],v[1:4]))
    return r
L=tum(lio_path); T=dict((round(t,3),p) for t,p in tum(truth_path))
A=[];B=[]
for t,p in L:
    k=round(t,3)
    if k in T: A.append(p);B.append(T[k])
n=len(A); ma=[sum(a[i] for a in A)/n for i in range(3)]; mb=[sum(b[i] for b in B)/n for i in range(3)]
S=[[sum((a[i]-ma[i])*(b[j]-mb[j]) for a,b in zip(A,B)) for j in range(3)] for i in range(3)]
Sxx,Sxy,Sxz=S[0];Syx,Syy,Syz=S[1];Szx,Szy,Szz=S[2]
N=[[Sxx+Syy+Szz,Syz-Szy,Szx-Sxz,Sxy-Syx],[Syz-Szy,Sxx-Syy-Szz,Sxy+Syx,Szx+Sxz],[Szx-Sxz,Sxy+Syx,-Sxx+Syy-Szz,Syz+Szy],[Sxy-Syx,Szx+Sxz,Syz+Szy,-Sxx-Syy+Szz]]
sh=sum(abs(x) for r in N for x in r)
M=[[N[i][j]+(sh if i==j else 0) for j in range(4)] for i in range(4)]
q=[1,0,0,0]
for _ in range(2000):
    q=[sum(M[i][j]*q[j] for j in range(4)) for i in range(4)]; s=math.sqrt(sum(x*x for x in q)); q=[x/s for x in q]
w,x,y,z=q
R=[[1-2*(y*y+z*z),2*(x*y-z*w),2*(x*z+y*w)],[2*(x*y+z*w),1-2*(x*x+z*z),2*(y*z-x*w)],[2*(x*z-y*w),2*(y*z+x*w),1-2*(x*x+y*y)]]
e=0
for a,b in zip(A,B):
    ra=[sum(R[i][j]*(a[j]-ma[j]) for j in range(3))+mb[i]-b[i] for i in range(3)]; e+=sum(v*v for v in ra)
ate=math.sqrt(e/n); dist=sum(math.dist(B[i],B[i+1]) for i in range(n-1))
print(f"ate={ate*1e3:.1f}mm ({100*ate/dist:.3f}% of {dist:.1f}m, n={n})")
